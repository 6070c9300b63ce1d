"""The frame replay against a naive reference that stores every obs stack as the env gave it."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxrl_hb.envs.atari import BreakoutHost, CountingHost, host_seeds
from jaxrl_hb.replay.frames import (
    FrameItem,
    SlotIndex,
    frame_buffer_nbytes,
    laned_frames,
    make_frame_buffer,
)
from jaxrl_hb.replay.uniform import NStepView


def _fill(host, buffer, capacity, steps=0, seed=0, actions=None):
    """Step `host` `steps` times with random actions (or with `actions` [steps, envs]),
    writing the replay; return its state and a reference list of (obs stack [envs, 4, 84,
    84], action, clipped reward, terminated, first) per step.
    """
    rng = np.random.default_rng(seed)
    obs = host.reset(host_seeds([seed], host.num_envs))
    first = np.ones(host.num_envs, bool)
    state = buffer.init(capacity)
    add = jax.jit(buffer.add)
    reference = []
    for t in range(steps if actions is None else len(actions)):
        if actions is None:
            action = rng.integers(0, host.num_actions, host.num_envs)
        else:
            action = actions[t]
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


def _all_slots(buffer, state, num_envs, gamma, horizon=None):
    count = int(buffer.num_sampleable(state))
    ages = np.repeat(np.arange(count), num_envs)
    envs = np.tile(np.arange(num_envs), count)
    index = SlotIndex(jax.vmap(lambda a: buffer.slot_of_age(state, a))(ages), jnp.asarray(envs))
    got = buffer.transition_at(state, index, gamma, horizon)
    return ages, envs, np.asarray(buffer.is_transition(state, index)), got


def _n_step_reference(reference, g, e, n, gamma):
    """The n-step transition from env step g of env e, walked step by step."""
    ret, m = 0.0, 0
    for k in range(n):
        _, _, reward, terminated, _ = reference[g + k]
        ret, m = ret + gamma**k * reward[e], k + 1
        if terminated[e]:
            break
        if k + 1 < n and reference[g + k + 2][4][e]:  # step g+k+1 was the auto-reset
            break
    done = bool(reference[g + m - 1][3][e])
    return ret, reference[g + m][0][e], done, 0.0 if done else gamma**m


def test_n_step_returns_by_hand_across_a_life_loss_a_game_end_and_the_wrap():
    """1 env, games of 7 steps, a life lost at step 4 and the game over at 7 (both
    `terminated`), rewards r = 1, 0, 1, 1, 0, 1, 1 (the actions), n = 3, gamma = 0.5."""
    host = CountingHost(num_envs=1, game_length=7, life_every=4)
    buffer = make_frame_buffer(20, batch_size=4, num_envs=1, n_step=3)
    # 3 games of 8 slots (7 steps + the auto-reset) and 3 steps of a 4th: the ring of 20
    # slots has wrapped (it holds steps 7-26); the hand values are the third game's.
    pattern = [1, 0, 1, 1, 0, 1, 1, 0]  # the 8th goes to the auto-reset
    actions = np.array([[pattern[g % 8]] for g in range(27)])
    state, reference = _fill(host, buffer, None, actions=actions)
    ages, _, valid, got = _all_slots(buffer, state, 1, 0.5)
    by_step = {27 - 1 - 3 - int(a): row for row, a in enumerate(ages)}  # env step -> row
    frame = lambda x: int(np.asarray(x)[-1, 0, 0])  # noqa: E731  (seed 0: step t of game)
    # step: (return, next obs's game step, terminated, discount)
    hand = {
        16: (1 + 0.5 * 0 + 0.25 * 1, 3, False, 0.125),  # 3 rewards, bootstrap from t=3
        17: (0 + 0.5 * 1 + 0.25 * 1, 4, True, 0.0),  # reaches the life loss: stops there
        18: (1 + 0.5 * 1, 4, True, 0.0),
        19: (1.0, 4, True, 0.0),  # the life-loss step itself
        20: (0 + 0.5 * 1 + 0.25 * 1, 7, True, 0.0),  # up to the game over
        22: (1.0, 7, True, 0.0),
    }
    for step, (ret, next_t, done, discount) in hand.items():
        row = by_step[step]
        assert valid[row]
        assert float(got.reward[row]) == pytest.approx(ret)
        assert frame(got.next_obs[row]) == next_t and frame(got.obs[row]) == step % 8
        assert bool(got.terminated[row]) == done and float(got.discount[row]) == discount
    assert not valid[by_step[23]]  # the auto-reset slot is no transition
    # The ring holds steps 7-26; the oldest sampleable is the first whose stack is in it.
    assert min(by_step) == 27 - 20 + 3 and max(by_step) == 27 - 1 - 3


@pytest.mark.parametrize("truncate_after, horizon", [(0, None), (5, None), (5, 2)])
def test_n_step_transitions_match_a_step_by_step_walk(truncate_after, horizon):
    """Every sampleable slot of a wrapped 2-env ring, games ended by terminals or cut by a
    time limit: returns never reach into the next game; a cut game bootstraps from its
    final stack. A horizon h < n samples what an h-step walk gives."""
    n, gamma = 4, 0.9
    host = CountingHost(num_envs=2, game_length=9, life_every=4, truncate_after=truncate_after)
    buffer = make_frame_buffer(2 * 30, batch_size=8, num_envs=2, n_step=n)
    actions = np.random.default_rng(0).integers(0, 4, (97, 2))
    state, reference = _fill(host, buffer, None, actions=actions)
    ages, envs, valid, got = _all_slots(buffer, state, 2, gamma, horizon)
    walked = n if horizon is None else horizon
    bootstrapped_cut = 0
    for row, (age, e) in enumerate(zip(ages, envs)):
        g = len(reference) - 1 - n - age
        assert valid[row] == (not reference[g + 1][4][e])
        if not valid[row]:
            continue
        ret, next_obs, done, discount = _n_step_reference(reference, g, e, walked, gamma)
        np.testing.assert_allclose(float(got.reward[row]), ret, rtol=1e-6)
        np.testing.assert_array_equal(got.obs[row], reference[g][0][e])
        np.testing.assert_array_equal(got.next_obs[row], next_obs)
        assert bool(got.terminated[row]) == done
        np.testing.assert_allclose(float(got.discount[row]), discount, rtol=1e-6)
        bootstrapped_cut += (not done) and discount > gamma**walked + 1e-6  # m < h rewards
    assert (bootstrapped_cut > 0) == (truncate_after > 0)


def test_n_step_sampling_needs_gamma_and_a_positive_n():
    buffer = make_frame_buffer(2 * 30, batch_size=8, num_envs=2, n_step=3)
    state, _ = _fill(CountingHost(num_envs=2), buffer, None, actions=np.ones((40, 2), int))
    with pytest.raises(ValueError, match="samples with gamma"):
        buffer.sample(state, jax.random.key(0))
    assert buffer.sample(state, jax.random.key(0), 0.99).discount.shape == (8,)
    with pytest.raises(ValueError, match="n_step=0"):
        make_frame_buffer(2 * 30, batch_size=8, num_envs=2, n_step=0)


def test_laned_n_step_sampler_uses_each_lanes_gamma():
    buffer = make_frame_buffer(2 * 30, batch_size=24, num_envs=2, n_step=3)
    actions = np.random.default_rng(2).integers(0, 4, (50, 2))
    states = [
        _fill(CountingHost(2, game_length=g, life_every=5), buffer, None, actions=actions)[0]
        for g in (9, 12)
    ]
    laned = jax.tree.map(lambda *x: jnp.stack(x), *states)
    keys, gammas = jax.random.split(jax.random.key(7), 2), jnp.array([0.99, 0.5])
    got = jax.jit(buffer.sample_lanes)(laned, keys, gammas)
    for lane, state in enumerate(states):
        want = buffer.sample(state, keys[lane], gammas[lane])
        for a, b in zip(jax.tree.leaves(got), jax.tree.leaves(want)):
            np.testing.assert_allclose(a[lane], b, rtol=1e-6)
    # An NStepView's horizon caps each lane's own sum (the loop passes one when annealing).
    view = NStepView(gamma=gammas, horizon=jnp.array([1, 3]))
    capped = laned_frames(buffer).sample_lanes(laned, keys, view)
    for lane in range(2):
        want = buffer.sample(states[lane], keys[lane], gammas[lane], horizon=[1, 3][lane])
        np.testing.assert_allclose(capped.reward[lane], want.reward, rtol=1e-6)
        np.testing.assert_allclose(capped.discount[lane], want.discount, rtol=1e-6)
    live = np.asarray(capped.discount[0])
    np.testing.assert_allclose(live[live > 0], 0.99, rtol=1e-6)  # horizon 1: one reward
    # Bootstrapped discounts are gamma^m of each lane's own gamma.
    for lane, gamma in enumerate((0.99, 0.5)):
        d = np.asarray(got.discount[lane])
        live = d[d > 0]
        powers = gamma ** np.arange(1, 4)
        assert len(live) and np.isclose(live[:, None], powers, rtol=1e-5).any(axis=1).all()
