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
