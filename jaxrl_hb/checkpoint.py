"""Orbax checkpoints of a whole TrainState (params, optimizer, replay, keys, env state).

Orbax stores plain, non-empty arrays: typed PRNG keys are stored as their raw uint32
data and re-wrapped on restore, and zero-size leaves (MJX data has some) are stored as
a one-element placeholder and rebuilt from the template on restore.
"""

import os

import jax
import jax.numpy as jnp
import orbax.checkpoint as ocp


def _is_key(x) -> bool:
    return isinstance(x, jax.Array) and jnp.issubdtype(x.dtype, jax.dtypes.prng_key)


def _storable_leaf(x):
    if _is_key(x):
        return jax.random.key_data(x)
    if jnp.size(x) == 0:
        return jnp.zeros((1,), jnp.asarray(x).dtype)
    return x


def _restored_leaf(stored, template):
    if _is_key(template):
        return jax.random.wrap_key_data(stored, impl=jax.random.key_impl(template))
    if jnp.size(template) == 0:
        return template
    return stored


def to_storable(tree):
    return jax.tree.map(_storable_leaf, tree)


def from_storable(stored, like):
    """Undo `to_storable`, taking key impls and empty leaves from the template `like`."""
    return jax.tree.map(_restored_leaf, stored, like)


def latest_step(directory: str) -> int | None:
    """The newest finished checkpoint step under `directory`, without creating anything.

    Finished steps are plain integer folder names; orbax writes into a `*-tmp` folder
    and renames it only once the save committed, so a half-written one is not counted.
    """
    if not os.path.isdir(directory):
        return None
    steps = [int(name) for name in os.listdir(directory) if name.isdigit()]
    return max(steps) if steps else None


def make_manager(directory: str, max_to_keep: int = 3) -> ocp.CheckpointManager:
    options = ocp.CheckpointManagerOptions(max_to_keep=max_to_keep, create=True)
    return ocp.CheckpointManager(os.path.abspath(directory), options=options)


def save(manager: ocp.CheckpointManager, step: int, train_state) -> None:
    manager.save(step, args=ocp.args.StandardSave(to_storable(train_state)))


def restore(manager: ocp.CheckpointManager, like, step: int | None = None):
    """Restore into the structure of `like` (the latest step if `step` is None)."""
    step = manager.latest_step() if step is None else step
    if step is None:
        raise FileNotFoundError(f"no checkpoint in {manager.directory}")
    target = to_storable(like)
    abstract = jax.tree.map(ocp.utils.to_shape_dtype_struct, target)
    stored = manager.restore(step, args=ocp.args.StandardRestore(abstract))
    return from_storable(stored, like)
