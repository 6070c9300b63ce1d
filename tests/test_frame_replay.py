"""The frame replay against a naive reference that stores every obs stack as the env gave it."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxrl_hb.envs.atari import BreakoutHost, CountingHost, host_seeds
from jaxrl_hb.frame_replay import FrameItem, SlotIndex, frame_buffer_nbytes, make_frame_buffer


def _fill(host, buffer, capacity, steps, seed=0):
    """Step `host` with random actions, writing the replay; return its state and a reference
    list of (obs stack [envs, 4, 84, 84], action, clipped reward, terminated, first) per step.
    """
    rng = np.random.default_rng(seed)
    obs = host.reset(host_seeds([seed], host.num_envs))
    first = np.ones(host.num_envs, bool)
    state = buffer.init(capacity)
    add = jax.jit(buffer.add)
    reference = []
    for _ in range(steps):
        action = rng.integers(0, host.num_actions, host.num_envs)
        out = host.step(action)
        reward = np.clip(out.reward, -1, 1)
        item = FrameItem(obs[:, -1], action, reward, out.terminated, first)
        state = add(state, jax.tree.map(jnp.asarray, item))
        reference.append((obs, action, reward, out.terminated, first))
        obs, first = out.obs, out.first
    return state, reference


def _check_against_reference(buffer, state, reference, num_envs):
    count = int(buffer.num_sampleable(state))
    ages = np.repeat(np.arange(count), num_envs)
    envs = np.tile(np.arange(num_envs), count)
    index = SlotIndex(jax.vmap(lambda a: buffer.slot_of_age(state, a))(ages), jnp.asarray(envs))
    got = buffer.transition_at(state, index)
    valid = np.asarray(buffer.is_transition(state, index))
    steps = len(reference)
    for row, (age, e) in enumerate(zip(ages, envs)):
        g = steps - 2 - age  # the env step that slot holds
        obs, action, reward, terminated, _ = reference[g]
        next_first = reference[g + 1][4][e]
        assert valid[row] == (not next_first)
        np.testing.assert_array_equal(got.obs[row], obs[e])
        if valid[row]:
            np.testing.assert_array_equal(got.next_obs[row], reference[g + 1][0][e])
            assert got.action[row] == action[e]
            assert got.reward[row] == reward[e] and got.terminated[row] == terminated[e]
    return valid


@pytest.mark.parametrize("capacity", [3 * 40, 3 * 25])  # allocated, and a smaller lane
def test_stacks_match_reference_across_games_and_wraparounds(capacity):
    host = CountingHost(num_envs=3, game_length=7, life_every=3)
    buffer = make_frame_buffer(3 * 40, batch_size=16, num_envs=3)
    state, reference = _fill(host, buffer, capacity, steps=131)  # several wraps of the ring
    assert int(state.size) == capacity // 3
    valid = _check_against_reference(buffer, state, reference, 3)
    assert not valid.all()  # some auto-reset slots were among the checked ones
    # Stacks at a game's start are zero-padded, and no stack mixes two games.
    assert any((reference[g][0][:, :3] == 0).all() for g in range(len(reference)))


def test_sampler_returns_only_transitions():
    host = CountingHost(num_envs=2, game_length=5, life_every=2)
    buffer = make_frame_buffer(2 * 30, batch_size=60, num_envs=2)
    state, reference = _fill(host, buffer, None, steps=77)
    keys = jax.random.split(jax.random.key(1), 8)
    index = jax.vmap(buffer.sample_index, (None, 0))(state, keys)
    assert np.asarray(jax.vmap(buffer.is_transition, (None, 0))(state, index)).all()
    batch = jax.vmap(buffer.sample, (None, 0))(state, keys)
    batch = jax.tree.map(lambda x: x.reshape((-1,) + x.shape[2:]), batch)
    assert batch.obs.shape == (480, 4, 84, 84) and batch.obs.dtype == jnp.uint8
    # Every sampled stack is one of the stacks the env really produced.
    seen = {reference[g][0][e].tobytes() for g in range(len(reference)) for e in range(2)}
    assert all(stack.tobytes() in seen for stack in np.asarray(batch.obs))
    assert all(stack.tobytes() in seen for stack in np.asarray(batch.next_obs))
    # Sampled next obs follow their obs: CountingHost frames count up by one per step.
    nxt, cur = np.asarray(batch.next_obs)[:, -1, 0, 0], np.asarray(batch.obs)[:, -1, 0, 0]
    assert ((nxt.astype(int) - cur) % 251 == 1).all()


def test_real_breakout_stacks_are_rebuilt_exactly():
    """Real ALE games (random play ends several games and many lives in 500 steps)."""
    host = BreakoutHost(num_envs=2, num_threads=1)
    buffer = make_frame_buffer(2 * 150, batch_size=32, num_envs=2)
    state, reference = _fill(host, buffer, None, steps=500, seed=3)
    host.close()
    firsts = np.array([r[4] for r in reference])
    assert firsts[1:].sum() >= 2  # the window crossed games
    valid = _check_against_reference(buffer, state, reference, 2)
    assert valid.mean() > 0.95


def test_memory_of_one_million_and_paper_sizes():
    assert frame_buffer_nbytes(1_000_000, 4) <= 7.5e9
    assert frame_buffer_nbytes(200_000, 4) <= 1.5e9
    # 8x less than storing both 4-frame stacks per transition
    assert frame_buffer_nbytes(200_000, 4) < 200_000 * 8 * 84 * 84 / 7.9


def test_too_small_memory_is_refused():
    with pytest.raises(ValueError, match="memory_size=40"):
        make_frame_buffer(40, batch_size=8, num_envs=4)


def test_laned_sampler_and_writer_equal_the_per_lane_ones():
    """sample_lanes/add_lanes (an explicit lane index, not vmap) against one lane at a time."""
    buffer = make_frame_buffer(2 * 30, batch_size=24, num_envs=2)
    states = [
        _fill(CountingHost(num_envs=2, game_length=g, life_every=2), buffer, cap, 50, seed=s)[0]
        for g, cap, s in ((5, None, 0), (6, 2 * 20, 1))
    ]
    laned = jax.tree.map(lambda *x: jnp.stack(x), *states)
    keys = jax.random.split(jax.random.key(7), 2)
    got = jax.jit(buffer.sample_lanes)(laned, keys)
    for lane, state in enumerate(states):
        want = buffer.sample(state, keys[lane])
        for a, b in zip(jax.tree.leaves(got), jax.tree.leaves(want)):
            np.testing.assert_array_equal(a[lane], b)
    item = FrameItem(
        frame=jnp.full((2, 2, 84, 84), 9, jnp.uint8),
        action=jnp.ones((2, 2), jnp.int32),
        reward=jnp.ones((2, 2)),
        terminated=jnp.zeros((2, 2), bool),
        first=jnp.zeros((2, 2), bool),
    )
    written = jax.jit(buffer.add_lanes)(laned, item)
    for lane, state in enumerate(states):
        want = buffer.add(state, jax.tree.map(lambda x: x[lane], item))
        for a, b in zip(jax.tree.leaves(written), jax.tree.leaves(want)):
            np.testing.assert_array_equal(a[lane], b)
