"""Orbax checkpoints of a whole TrainState (params, optimizer, replay, keys, env state).

Orbax stores plain, non-empty arrays: typed PRNG keys are stored as their raw uint32
data and re-wrapped on restore, and zero-size leaves (MJX data has some) are stored as
a one-element placeholder and rebuilt from the template on restore.
"""

import os
import shutil
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np
import orbax.checkpoint as ocp


def _is_key(x) -> bool:
    return isinstance(x, jax.Array) and jnp.issubdtype(x.dtype, jax.dtypes.prng_key)


def _storable_leaf(x):
    if _is_key(x):
        return jax.random.key_data(x)
    if jnp.size(x) == 0:
        # numpy, not a device array: in a multi-host run a device placeholder would be
        # local to one host, which orbax cannot save; numpy is written by the primary host.
        return np.zeros((1,), np.dtype(x.dtype))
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
    steps = finished_steps(directory)
    return steps[-1] if steps else None


# Checkpoints kept per run; the disk preflight counts these plus the one being written.
KEPT = 3


def make_manager(directory: str, max_to_keep: int = KEPT) -> ocp.CheckpointManager:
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


def partial_saves(directory: str) -> list[str]:
    """The `*-tmp` folders of saves that never committed."""
    if not os.path.isdir(directory):
        return []
    return [name for name in os.listdir(directory) if "tmp" in name and not name.isdigit()]


def remove_partial(directory: str, settle_seconds: float = 5.0) -> list[str]:
    """Delete the `*-tmp` folders of saves that never committed; return their names.

    A failed async save can still have writer threads finishing after orbax reported
    the failure: they may recreate files in the folder being deleted. So this repeats
    until the folder stays gone for 0.2 s, for up to `settle_seconds`.
    """
    removed: list[str] = []
    deadline = time.monotonic() + settle_seconds
    while partial := partial_saves(directory):
        for name in partial:
            shutil.rmtree(os.path.join(directory, name), ignore_errors=True)
        removed += [name for name in partial if name not in removed]
        if time.monotonic() > deadline:
            break
        time.sleep(0.2)  # long enough for a late writer to show itself
    return removed


def finished_steps(directory: str) -> list[int]:
    """Every finished checkpoint step under `directory`, oldest first."""
    if not os.path.isdir(directory):
        return []
    return sorted(int(name) for name in os.listdir(directory) if name.isdigit())


def restore_agent(directory: str, step: int, agent_like):
    """Only the agent state of checkpoint `step` (no replay is read): (agent, env_steps).

    agent_like: the agent pytree (arrays or ShapeDtypeStructs, [lanes] leading axis).
    Both trainers' states hold `agent` and `env_steps`; orbax's partial restore reads
    just those, so evaluating a run needs a few MB, not its replay's GBs.
    """
    like = to_storable({"agent": agent_like})
    target = jax.tree.map(ocp.utils.to_shape_dtype_struct, like)
    lanes = jax.tree.leaves(target)[0].shape[0]
    target["env_steps"] = jax.ShapeDtypeStruct((lanes,), jnp.int32)
    # The manager saves its single item under "default" (ocp.args.StandardSave).
    path = os.path.join(os.path.abspath(directory), str(step), "default")
    restored = ocp.PyTreeCheckpointer().restore(
        path,
        args=ocp.args.PyTreeRestore(
            item=target,
            restore_args=ocp.checkpoint_utils.construct_restore_args(target),
            partial_restore=True,
        ),
    )
    agent = from_storable({"agent": restored["agent"]}, {"agent": agent_like})["agent"]
    return agent, restored["env_steps"]


def describe_error(err: Exception) -> str:
    """One line for an orbax failure ("Type: first line of its message"): orbax raises many
    exception types, with multi-line messages, for corrupt or mismatched checkpoints."""
    lines = str(err).strip().splitlines()
    return f"{type(err).__name__}: {(lines[0] if lines else '')[:200]}"


# What Python reports when a callback reaches an asyncio loop that has already closed.
LOOP_CLOSED = "Event loop is closed"


def is_abandoned_write(unraisable) -> bool:
    """Whether an unraisable exception (`sys.unraisablehook`'s argument) is a write of a
    failed save calling back into the event loop orbax closed when the save failed."""
    error = unraisable.exc_value
    return isinstance(error, RuntimeError) and str(error) == LOOP_CLOSED


def drop_abandoned_write_reports() -> None:
    """Keep the reports of a failed save's abandoned writes off stderr.

    When one array of an async save fails (a full disk), orbax ends the save's event loop
    while tensorstore's writes of the other arrays are still in flight; each of them then
    calls back into the closed loop, and Python prints that as an unraisable exception, a
    traceback per write, on stderr. The failure itself reaches the run as an exception
    and is reported in one line, so these (and only these) are dropped; every other
    unraisable exception goes to the hook that was there before. Idempotent.
    """
    previous = sys.unraisablehook
    if getattr(previous, "drops_abandoned_writes", False):
        return

    def hook(unraisable):
        if not is_abandoned_write(unraisable):
            previous(unraisable)

    hook.drops_abandoned_writes = True
    sys.unraisablehook = hook
