"""Small pytree helpers shared by the agents and the loops."""

import chex
import jax
import jax.numpy as jnp

from jaxrl_hb.types import PyTree


def apply_lr(updates: PyTree, lr: chex.Array) -> PyTree:
    """Scale optimizer directions by -lr. The rate is an hparams leaf (sweepable), not a
    constant frozen into the optimizer."""
    return jax.tree.map(lambda u: -lr * u, updates)


def select_tree(pred: chex.Array, on_true: PyTree, on_false: PyTree) -> PyTree:
    """Leafwise `where(pred, on_true, on_false)`: a branch-free cond that vmaps."""
    return jax.tree.map(lambda a, b: jnp.where(pred, a, b), on_true, on_false)
