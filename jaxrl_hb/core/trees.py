"""Shared pytrees and aliases used across envs, buffers, agents and the training loop."""

from typing import Any

import chex
import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

PyTree = Any


@struct.dataclass
class Transition:
    """One environment step as stored in replay.

    Leading axes are whatever the caller batches over: `[envs]` when written by the
    loop, `[batch]` when sampled.
    """

    obs: chex.Array  # [..., obs_dim] float32
    action: chex.Array  # [..., action_dim] float32
    reward: chex.Array  # [...] float32
    next_obs: chex.Array  # [..., obs_dim] float32: the true next obs, before any auto-reset
    terminated: chex.Array  # [...] bool: True only at a real terminal (no bootstrap)
    # [...] float32, n-step replay only: the factor on the bootstrap value Q(next_obs),
    # gamma^m (1 - terminated) after m rewards summed into `reward`. None: one step, and
    # the agent applies its own gamma (every 1-step path, bit for bit as before).
    discount: chex.Array | None = None


def tree_nbytes(tree) -> int:
    """Bytes of every array (or ShapeDtypeStruct) leaf of a pytree; PRNG keys not counted."""
    return sum(
        int(np.prod(leaf.shape)) * np.dtype(leaf.dtype).itemsize
        for leaf in jax.tree.leaves(tree)
        if not jnp.issubdtype(leaf.dtype, jax.dtypes.prng_key)
    )
