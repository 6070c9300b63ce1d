"""Orbax round trips of whole training states, typed keys and empty MJX leaves included."""

import jax
import jax.numpy as jnp

from jaxrl_hb.envs.hopper import HopperMJX
from jaxrl_hb.store import checkpoint

from helpers import probe_hparams, probe_trainer


def _assert_same(a, b):
    leaves_a, leaves_b = jax.tree.leaves(a), jax.tree.leaves(b)
    assert len(leaves_a) == len(leaves_b)
    for x, y in zip(leaves_a, leaves_b):
        if jnp.issubdtype(x.dtype, jax.dtypes.prng_key):
            x, y = jax.random.key_data(x), jax.random.key_data(y)
        assert x.shape == y.shape and x.dtype == y.dtype
        assert bool(jnp.array_equal(x, y))


def test_train_state_round_trip_and_training_continues_identically(tmp_path):
    _, _, trainer = probe_trainer()
    hparams = probe_hparams()
    run_chunk = jax.jit(trainer.run_chunk)
    state, _ = run_chunk(trainer.init(jax.random.key(0), hparams), hparams)
    manager = checkpoint.make_manager(str(tmp_path / "ckpt"))
    checkpoint.save(manager, 100, state)
    manager.wait_until_finished()

    template = trainer.init(jax.random.key(99), hparams)  # same structure, other values
    restored = checkpoint.restore(manager, template)
    _assert_same(restored, state)
    continued, m1 = run_chunk(restored, hparams)
    reference, m2 = run_chunk(state, hparams)
    _assert_same(continued, reference)
    _assert_same(m1, m2)


def test_mjx_env_state_with_empty_leaves_round_trips(tmp_path):
    env = HopperMJX(num_envs=2, physics="euler-4iter")
    state = env.reset(jax.random.key(5))
    assert any(leaf.size == 0 for leaf in jax.tree.leaves(state.physics))
    manager = checkpoint.make_manager(str(tmp_path / "ckpt"))
    checkpoint.save(manager, 0, state)
    manager.wait_until_finished()
    _assert_same(checkpoint.restore(manager, env.reset(jax.random.key(6))), state)


def test_keeps_only_the_last_three(tmp_path):
    manager = checkpoint.make_manager(str(tmp_path / "ckpt"), max_to_keep=3)
    for step in range(5):
        checkpoint.save(manager, step, {"w": jnp.full((3,), step)})
    manager.wait_until_finished()
    assert sorted(manager.all_steps()) == [2, 3, 4]
    assert int(checkpoint.restore(manager, {"w": jnp.zeros((3,), jnp.int32)})["w"][0]) == 4


def test_host_checkpoints_of_the_two_loop_layout_migrate_and_restore(tmp_path):
    """A Breakout state saved with `obs`/`first` at the top (before the one loop) is moved
    under `env` by scripts/migrate_host_checkpoints.py and then restores as saved."""
    import os
    import sys

    from jaxrl_hb.algos.dqn import recipe
    from jaxrl_hb.envs.atari import CountingHost
    from jaxrl_hb.launch.config import from_preset, lanes, stack_lanes, validate

    sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "scripts"))
    from migrate_host_checkpoints import migrate

    config = validate(
        from_preset(
            "default",
            algo="dqn",
            num_envs=2,
            memory_size=64,
            learning_starts=32,
            batch_size=4,
            periods_per_chunk=2,
            chunk_unroll=1,
        )  # fmt: skip
    )
    lane_configs = lanes(config)
    runtime = recipe.build_runtime(config, lane_configs, host_factory=CountingHost)
    hparams = stack_lanes(lane_configs)
    state = runtime.init(jnp.stack([jax.random.key(1)]), hparams)
    state, _ = runtime.run_chunk(state, hparams)
    old_layout = {
        "agent": state.agent,
        "buffer": state.buffer,
        "obs": state.env.obs,
        "first": state.env.first,
        "key": state.key,
        "env_steps": state.env_steps,
    }
    run_dir = tmp_path / "run"
    manager = checkpoint.make_manager(str(run_dir / "checkpoints"))
    checkpoint.save(manager, 8, old_layout)
    manager.wait_until_finished()
    assert migrate(str(run_dir)) == [8]
    assert migrate(str(run_dir)) == []  # already migrated: left alone
    manager = checkpoint.make_manager(str(run_dir / "checkpoints"))
    _assert_same(checkpoint.restore(manager, state), state)
