"""The chunked loop on a JAX env: compiles once, seeds matter, same seed is bit-identical,
lanes are independent runs."""

import chex
import jax
import jax.numpy as jnp
import numpy as np

from helpers import probe_hparams, probe_trainer


def _leaves_equal(a, b) -> bool:
    return all(bool(jnp.array_equal(x, y)) for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)))


def _run(trainer, hparams, seed, chunks):
    run_chunk = jax.jit(trainer.run_chunk)
    state = trainer.init(jax.random.key(seed), hparams)
    history = []
    for _ in range(chunks):
        state, metrics = run_chunk(state, hparams)
        history.append(metrics)
    return state, history


def test_run_chunk_traces_once_across_chunks():
    _, _, trainer = probe_trainer()
    run_chunk = jax.jit(chex.assert_max_traces(trainer.run_chunk, n=1))
    hparams = probe_hparams()
    state = trainer.init(jax.random.key(0), hparams)
    for chunk in range(4):
        # new hparam values are new array leaves, not new static args: still no retrace
        state, metrics = run_chunk(state, probe_hparams(gamma=0.9 - 0.01 * chunk))
    assert int(metrics.env_steps) == 4 * 25 * 4


def test_chunk_metrics_count_steps_episodes_and_updates():
    _, _, trainer = probe_trainer(num_envs=4, periods_per_chunk=25, updates_per_step=4)
    _, history = _run(trainer, probe_hparams(learning_starts=64), seed=0, chunks=2)
    first, second = history
    assert int(first.env_steps) == 100 and int(second.env_steps) == 200
    assert int(first.episodes) == 4 * 1  # 25 steps per chunk, episodes of 20 steps
    # updates begin once 64 env steps are in: vector steps 16..25 of the first chunk
    assert int(first.updates) == (25 - 15) * 4
    assert int(second.updates) == 25 * 4
    assert float(first.episode_length) == 20.0


def test_two_seeds_differ_and_one_seed_twice_is_bit_identical():
    _, _, trainer = probe_trainer()
    hparams = probe_hparams()
    a, hist_a = _run(trainer, hparams, seed=1, chunks=3)
    b, hist_b = _run(trainer, hparams, seed=1, chunks=3)
    c, _ = _run(trainer, hparams, seed=2, chunks=3)
    assert _leaves_equal(a.agent, b.agent)
    assert _leaves_equal(hist_a, hist_b)
    assert not _leaves_equal(a.agent.actor_params, c.agent.actor_params)
    assert not _leaves_equal(a.agent.critic_params, c.agent.critic_params)


def test_vmapped_lanes_equal_single_runs():
    """Hyperparameters are array leaves: a vmapped pair of lanes is two independent runs."""
    _, _, trainer = probe_trainer()
    _, _, laned = probe_trainer(num_lanes=2)
    lane_hparams = [probe_hparams(gamma=0.9), probe_hparams(gamma=0.5, critic_lr=3e-3)]
    stacked = jax.tree.map(lambda *x: jnp.stack(x), *lane_hparams)
    keys = jnp.stack([jax.random.key(7), jax.random.key(8)])
    state = laned.init(keys, stacked)
    run_lanes = jax.jit(laned.run_chunk)
    for _ in range(2):
        state, metrics = run_lanes(state, stacked)
    for lane, (seed, hparams) in enumerate(zip([7, 8], lane_hparams)):
        single, history = _run(trainer, hparams, seed=seed, chunks=2)
        lane_state = jax.tree.map(lambda x: x[lane], state)
        for x, y in zip(jax.tree.leaves(lane_state.agent), jax.tree.leaves(single.agent)):
            np.testing.assert_allclose(x, y, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(
            metrics.agent["q_mean"][lane], history[-1].agent["q_mean"], rtol=1e-5
        )


def _laned_probe_loop(**spec_overrides):
    """The probe DDPG loop on 2 lanes with LoopSpec fields overridden."""
    from jaxrl_hb.engine.loop import LoopSpec, make_loop
    from jaxrl_hb.envs.sides import jax_env_side
    from jaxrl_hb.replay.uniform import example_transition, laned_uniform, make_uniform_buffer

    env, agent, _ = probe_trainer(num_lanes=2)
    buffer = make_uniform_buffer(
        2048, 32, env.num_envs, example_transition(env.obs_dim, env.action_dim)
    )
    spec = dict(num_lanes=2, steps_per_period=1, updates_per_period=4, periods_per_chunk=25)
    spec.update(spec_overrides)
    loop = make_loop(
        jax_env_side(env), agent, laned_uniform(buffer), LoopSpec(**spec), lambda hp: hp.memory_size
    )
    hparams = jax.tree.map(lambda *x: jnp.stack(x), probe_hparams(), probe_hparams(gamma=0.5))
    keys = jnp.stack([jax.random.key(3), jax.random.key(4)])
    return loop, loop.init(keys, hparams), hparams


def test_warmup_chunk_learns_nothing_and_reports_no_updates():
    loop, state, hparams = _laned_probe_loop()
    after, metrics = jax.jit(loop.run_chunk, static_argnums=2)(state, hparams, False)
    assert _leaves_equal(after.agent, state.agent)  # no update ran
    np.testing.assert_array_equal(metrics.updates, [0, 0])
    assert np.isnan(np.asarray(metrics.agent["critic_loss"])).all()
    np.testing.assert_array_equal(after.buffer.size, [100, 100])  # 25 steps x 4 envs written


def test_deferred_writes_fill_the_replay_as_per_step_writes_do():
    """Where the writes happen is a parameter: written at the chunk's end or per step, a
    warm-up chunk leaves the same replay (same items, same order) and the same envs."""
    loop, state, hparams = _laned_probe_loop()
    deferred, _, _ = _laned_probe_loop(defer_writes=True)
    now, _ = jax.jit(loop.run_chunk, static_argnums=2)(state, hparams, False)
    later, _ = jax.jit(deferred.run_chunk, static_argnums=2)(state, hparams, False)
    assert _leaves_equal(now.buffer, later.buffer)
    assert _leaves_equal(now.env, later.env)


def test_periods_of_several_steps_count_their_updates():
    """Two vector steps per period, 3 updates each: the updates count per period."""
    loop, state, hparams = _laned_probe_loop(steps_per_period=2, updates_per_period=3)
    run = jax.jit(loop.run_chunk)
    for _ in range(2):
        state, metrics = run(state, hparams)
    np.testing.assert_array_equal(metrics.env_steps, [2 * 25 * 2 * 4] * 2)
    np.testing.assert_array_equal(metrics.updates, [25 * 3] * 2)  # all periods past 64 steps
    assert np.isfinite(np.asarray(metrics.agent["critic_loss"])).all()


def test_period_keys_split_each_step_three_ways_and_the_updates_from_its_last():
    from jaxrl_hb.engine.loop import LoopSpec, period_keys

    spec = LoopSpec(1, steps_per_period=2, updates_per_period=3, periods_per_chunk=1)
    next_key, act, updates = period_keys(jax.random.key(0), spec)
    k1, a1, _ = jax.random.split(jax.random.key(0), 3)
    k2, a2, learn = jax.random.split(k1, 3)
    assert act.shape == (2,) and updates.shape == (3, 2)
    data = jax.random.key_data
    assert _leaves_equal(data(next_key), data(k2))
    assert _leaves_equal(data(act), data(jnp.stack([a1, a2])))
    expected = jax.vmap(jax.random.split)(jax.random.split(learn, 3))
    assert _leaves_equal(data(updates), data(expected))
