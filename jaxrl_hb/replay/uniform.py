"""Functional replay buffers over device arrays.

`make_uniform_buffer(memory_size, batch_size, add_batch_size, example)` returns a
`ReplayBuffer(init, add, sample)` of pure functions over a `BufferState`. The ring's
live capacity is a leaf of the state (<= the allocated `memory_size`), so lanes of a
vmapped sweep can each wrap at their own memory size.
"""

from collections.abc import Callable
from typing import NamedTuple

import chex
import jax
import jax.numpy as jnp
from flax import struct

from jaxrl_hb.core.trees import PyTree, Transition, tree_nbytes


@struct.dataclass
class BufferState:
    data: PyTree  # every leaf [memory_size, ...]
    position: chex.Array  # int32 scalar: next slot to write
    size: chex.Array  # int32 scalar: number of filled slots (<= capacity)
    # int32 scalar: this lane's live ring size (its memory_size hparam), <= the allocated
    # memory_size; named `capacity` in checkpoints, so it keeps that name.
    capacity: chex.Array


class ReplayBuffer(NamedTuple):
    init: Callable[..., BufferState]  # (capacity=None) -> BufferState
    add: Callable[[BufferState, PyTree], BufferState]  # items: leaves [add_batch_size, ...]
    sample: Callable[[BufferState, chex.PRNGKey], PyTree]  # -> leaves [batch_size, ...]


class LaneReplay(NamedTuple):
    """A replay as the loop uses it: one BufferState per lane.

    init(memory_size) -> one lane's state; add_lanes(states, items [lanes, envs, ...]);
    sample(state, key, hparams) -> one lane's batch; sample_lanes(states, keys [lanes],
    hparams [lanes]) -> batches [lanes, batch, ...].
    """

    init: Callable
    add_lanes: Callable
    sample: Callable
    sample_lanes: Callable


class NStepView(NamedTuple):
    """What an n-step replay samples with when an agent anneals them (`Agent.replay_view`):
    gamma float32 and horizon int32 (1..n_step), each a scalar per lane."""

    gamma: chex.Array
    horizon: chex.Array


def _check_positive(name: str, value: int) -> None:
    if not isinstance(value, int) or value < 1:
        raise ValueError(f"{name}={value!r} must be a positive integer")


def make_uniform_buffer(
    memory_size: int, batch_size: int, add_batch_size: int, example: PyTree
) -> ReplayBuffer:
    """A circular buffer sampled uniformly (with replacement) over filled slots.

    example: one item (no leading axis) giving each leaf's shape and dtype.
    add_batch_size: items written per `add` call (e.g. the number of envs).
    """
    _check_positive("memory_size", memory_size)
    _check_positive("batch_size", batch_size)
    _check_positive("add_batch_size", add_batch_size)
    if batch_size > memory_size:
        raise ValueError(f"batch_size={batch_size} is larger than the replay memory {memory_size}")
    if add_batch_size > memory_size:
        raise ValueError(
            f"add_batch_size={add_batch_size} is larger than the replay memory {memory_size}"
        )

    def init(capacity=None) -> BufferState:
        data = jax.tree.map(
            lambda x: jnp.zeros((memory_size,) + jnp.shape(x), jnp.asarray(x).dtype), example
        )
        cap = memory_size if capacity is None else capacity
        return BufferState(
            data=data,
            position=jnp.zeros((), jnp.int32),
            size=jnp.zeros((), jnp.int32),
            capacity=jnp.asarray(cap, jnp.int32),
        )

    def add(state: BufferState, items: PyTree) -> BufferState:
        slots = (state.position + jnp.arange(add_batch_size)) % state.capacity
        data = jax.tree.map(lambda buf, x: buf.at[slots].set(x), state.data, items)
        return state.replace(
            data=data,
            position=(state.position + add_batch_size) % state.capacity,
            size=jnp.minimum(state.size + add_batch_size, state.capacity),
        )

    def sample(state: BufferState, key: chex.PRNGKey) -> PyTree:
        # maxval of at least 1 keeps an empty buffer from producing an invalid range;
        # the loop never samples before `learning_starts` items are in.
        idx = jax.random.randint(key, (batch_size,), 0, jnp.maximum(state.size, 1))
        return jax.tree.map(lambda buf: buf[idx], state.data)

    return ReplayBuffer(init=init, add=add, sample=sample)


def buffer_nbytes(memory_size: int, example: PyTree) -> int:
    """Bytes the buffer's arrays will take, computed before anything is allocated.

    example: one item's arrays, or their shapes (`jax.eval_shape`, which builds nothing)."""
    return memory_size * tree_nbytes(example)


def example_transition(obs_dim: int, action_dim: int) -> Transition:
    """One float32 transition (no leading axis): the replay layout for MLP agents."""
    return Transition(
        obs=jnp.zeros((obs_dim,), jnp.float32),
        action=jnp.zeros((action_dim,), jnp.float32),
        reward=jnp.zeros((), jnp.float32),
        next_obs=jnp.zeros((obs_dim,), jnp.float32),
        terminated=jnp.zeros((), bool),
    )


def laned_uniform(buffer: ReplayBuffer) -> LaneReplay:
    """A uniform `ReplayBuffer` per lane (its items: [envs, ...] per lane and step)."""
    sample = lambda state, key, hparams: buffer.sample(state, key)  # noqa: E731
    return LaneReplay(
        init=buffer.init,
        add_lanes=jax.vmap(buffer.add),
        sample=sample,
        sample_lanes=jax.vmap(sample),
    )
