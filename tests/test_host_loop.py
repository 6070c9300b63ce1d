"""The host bridge and the host-env training loop, against the counting fake env (no ALE)."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxrl_hb.algos.dqn import recipe
from jaxrl_hb.algos.dqn.recipe import lanes_unrolled
from jaxrl_hb.envs.atari import CountingHost, host_seeds
from jaxrl_hb.envs.host_bridge import make_host_step
from jaxrl_hb.launch.config import from_preset, lanes, stack_lanes, validate


def test_ordered_callback_runs_every_step_once_in_order():
    host = CountingHost(num_envs=3)
    host.reset(np.array([0, 100, 200]))
    host_step = make_host_step(host)

    @jax.jit
    def rollout():
        def step(_, t):
            actions = (t + jnp.arange(3)) % 4
            out = host_step(actions)
            return None, (actions, out.reward, out.obs[:, -1, 0, 0])

        return jax.lax.scan(step, None, jnp.arange(40))[1]

    actions, rewards, pixels = jax.device_get(rollout())
    assert host.calls == 40
    np.testing.assert_array_equal(np.stack(host.actions), actions)  # none dropped or reordered
    # The reward of a step is its action, except at the auto-reset steps (reward 0).
    games = np.arange(40) % (host.game_length + 1) == host.game_length
    np.testing.assert_array_equal(rewards[~games], actions[~games])
    assert (rewards[games] == 0).all()
    # Frames count up by one per step within a game: results come back in order too.
    steps_in_game = np.arange(40) % (host.game_length + 1)
    np.testing.assert_array_equal(pixels[:, 1], (100 + np.where(games, 0, steps_in_game + 1)) % 251)


def _config(**overrides):
    values = dict(
        algo="dqn",
        num_envs=2,
        memory_size=2 * 64,
        learning_starts=2 * 20,
        batch_size=8,
        periods_per_chunk=6,
        chunk_unroll=1,  # a rolled loop compiles faster; speed is not under test here
        train_frequency=2,
        target_update_every=5,
        seed=3,
    )
    values.update(overrides)
    return validate(from_preset("nature", **values))


def _train(config, lane_configs, chunks):
    hosts = []

    def factory(n):
        hosts.append(CountingHost(n, game_length=9, life_every=4))
        return hosts[-1]

    runtime = recipe.build_runtime(config, lane_configs, host_factory=factory)
    hparams = stack_lanes(lane_configs)
    keys = jnp.stack([jax.random.split(jax.random.key(c.seed))[0] for c in lane_configs])
    state = runtime.init(keys, hparams)
    history = []
    for _ in range(chunks):
        state, metrics = runtime.run_chunk(state, hparams)
        history.append(jax.device_get(metrics))
    return state, history, hosts[0]


@pytest.fixture(scope="module")
def two_lanes():
    config = _config(seeds=2)
    return config, _train(config, lanes(config), chunks=5)


def test_host_loop_counts_and_replay_contents(two_lanes):
    config, (state, history, host) = two_lanes
    periods = 5 * config.periods_per_chunk
    assert host.calls == periods * config.steps_per_period  # every vector step, once
    assert host.num_envs == 2 * config.num_envs  # both lanes' envs in one host call
    np.testing.assert_array_equal(state.env_steps, [periods * config.num_envs] * 2)
    # Replay slot t holds the action the host received at call t, per lane and env.
    sent = np.stack(host.actions).reshape(host.calls, 2, config.num_envs)
    written = int(state.buffer.size[0])
    np.testing.assert_array_equal(
        np.asarray(state.buffer.data.action[:, :written]), np.moveaxis(sent[:written], 1, 0)
    )
    # ...and the newest frame of the obs it acted on: CountingHost pixel = seed + t.
    seeds = host_seeds([config.seed, config.seed + 1], config.num_envs).reshape(2, -1)
    pixel = np.asarray(state.buffer.data.frame[:, :written, :, 0, 0])  # [lanes, t, envs]
    t = np.arange(written) % 10  # game_length 9 + ALE's auto-reset step
    np.testing.assert_array_equal(pixel, (seeds[:, None, :] + t[None, :, None]) % 251)
    # Games of 9 steps end at calls 9, 19, 29, ...: every env reports each with score.
    games = sum(int(m.episodes[0]) for m in history)
    assert games == (host.calls // 10) * config.num_envs
    updates = sum(int(m.updates[0]) for m in history)
    assert (
        updates
        == sum(1 for p in range(periods) if (p + 1) * config.num_envs >= config.learning_starts)
        * config.updates_per_period
    )
    assert np.isfinite([m.agent["loss"][0] for m in history[-2:]]).all()
    assert history[-1].agent["epsilon"][0] < 1.0


def test_a_lane_equals_its_single_run_and_seeds_differ(two_lanes):
    config, (state, _, _) = two_lanes
    single_config = dataclasses.replace(config, seeds=1, seed=config.seed + 1)
    single, _, _ = _train(single_config, [single_config], chunks=5)
    lane = jax.tree.map(lambda x: x[1], state.agent.params)
    np.testing.assert_allclose(
        jax.tree.leaves(lane)[0], jax.tree.leaves(single.agent.params)[0][0], rtol=1e-5, atol=1e-6
    )
    for a, b in zip(jax.tree.leaves(lane), jax.tree.leaves(single.agent.params)):
        np.testing.assert_allclose(a, b[0], rtol=1e-4, atol=1e-6)
    other = jax.tree.map(lambda x: x[0], state.agent.params)
    assert not np.allclose(jax.tree.leaves(other)[0], jax.tree.leaves(lane)[0])


def test_lanes_train_the_same_vmapped_or_unrolled(two_lanes):
    # On CPU "auto" unrolls the lanes (a vmapped conv is a slow grouped conv there); the
    # vmapped program must learn the same thing, to float rounding.
    config, (state, history, _) = two_lanes
    assert lanes_unrolled(config, 2) == (jax.default_backend() == "cpu")
    vmapped_config = dataclasses.replace(config, lane_batching="vmap")
    assert not lanes_unrolled(vmapped_config, 2)
    assert lanes_unrolled(vmapped_config, 1)  # a single lane is never vmapped
    assert lanes_unrolled(dataclasses.replace(config, lane_batching="unroll"), 2)
    vmapped, vmapped_history, _ = _train(vmapped_config, lanes(vmapped_config), chunks=5)
    for a, b in zip(jax.tree.leaves(state.agent.params), jax.tree.leaves(vmapped.agent.params)):
        np.testing.assert_allclose(a, b, rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(
        history[-1].agent["loss"], vmapped_history[-1].agent["loss"], rtol=1e-4
    )


def test_train_updates_multiplies_the_updates_of_every_period():
    """--train-updates 2 makes two gradient updates where one was made (twice the replay
    ratio): the same env steps, twice the updates in every learning chunk."""
    once, twice = _config(), _config(train_updates=2)
    assert twice.updates_per_period == 2 * once.updates_per_period
    counts = {}
    for config in (once, twice):
        state, history, _ = _train(config, lanes(config), chunks=4)
        counts[config.train_updates] = [int(m.updates[0]) for m in history]
        assert int(state.agent.updates[0]) == sum(counts[config.train_updates])
    assert sum(counts[1]) > 0
    assert counts[2] == [2 * n for n in counts[1]]
    every_step = _config(train_frequency=1)
    described = ((once, "1 update per 2 agent steps"), (twice, "2 updates per 2"))
    for config, says in (*described, (every_step, "1 update per agent step,")):
        runtime = recipe.build_runtime(config, lanes(config), host_factory=CountingHost)
        assert says in runtime.description, runtime.description
        runtime.close()


def test_data_efficient_pieces_train_through_the_host_loop():
    """n-step replay, dueling head, random shifts and a shared target, on 2 lanes of
    different gamma: one update per agent step once learning starts."""
    config = _config(
        n_step=3,
        dueling=True,
        augment=True,
        train_frequency=1,
        target_update_every=1,
        periods_per_chunk=4,
        learning_starts=2 * 24,
        sweep=(("gamma", (0.99, 0.5)),),
    )
    assert config.updates_per_period == config.num_envs  # 1 update per agent step
    lane_configs = lanes(config)
    state, history, _ = _train(config, lane_configs, chunks=9)
    updates = sum(int(m.updates[0]) for m in history)
    periods = 9 * config.periods_per_chunk
    learning = sum(1 for p in range(periods) if (p + 1) * config.num_envs >= config.learning_starts)
    assert updates == learning * config.num_envs  # one per agent step of those periods
    assert np.isfinite([m.agent["loss"] for m in history[-3:]]).all()
    assert "DuelingHead_0" in state.agent.params["params"]
    # Q' is Q (a shared target): no copy is kept, so the target leaf is not the params
    same = jax.tree.map(np.array_equal, state.agent.target_params, state.agent.params)
    assert not any(jax.tree.leaves(same))
    assert [lane.gamma for lane in lane_configs] == [0.99, 0.5]


def test_the_loop_samples_with_the_annealed_horizon():
    """n-step 3 with an annealing that keeps the horizon at 3 for this run's updates
    (3 -> 1 over 10^6 updates rounds to 3 for the first ~166k) trains as plain n-step 3;
    one that reaches horizon 1 after the first update trains otherwise."""
    base = dict(n_step=3, train_frequency=1, learning_starts=2 * 24, periods_per_chunk=4)
    runs = {}
    for name, extra in {
        "plain": {},
        "inert": dict(anneal_updates=10**6, n_step_final=1),
        "active": dict(anneal_updates=1, n_step_final=1),
    }.items():
        config = _config(**base, **extra)
        _, history, _ = _train(config, lanes(config), chunks=9)
        runs[name] = np.array([m.agent["loss"][0] for m in history[-3:]])
    assert np.isfinite(runs["plain"]).all()
    np.testing.assert_allclose(runs["inert"], runs["plain"], rtol=1e-4)
    assert not np.allclose(runs["active"], runs["plain"], rtol=1e-2)
