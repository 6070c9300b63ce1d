"""The agent protocol (`Agent`: a NamedTuple of pure functions) and the small pytree
helpers the agents and loops share."""

from collections.abc import Callable
from typing import NamedTuple

import chex
import jax
import jax.numpy as jnp

from jaxrl_hb.core.trees import PyTree


class Agent(NamedTuple):
    """What the training loop needs from an agent; hparams are array leaves (sweepable).

    init(key, hparams) -> agent_state
    act(agent_state, obs [envs, obs_dim], key, hparams, env_step) -> action [envs, ...]
    greedy(agent_state, obs [envs, obs_dim]) -> action [envs, ...]
    update(agent_state, batch (Transition, leaves [batch, ...]), hparams, key)
        -> (agent_state, metrics: dict of scalars)
    exploration(hparams, env_step) -> scalar, logged as "epsilon" (None: nothing logged)
    update_block(agent_state, batches (leaves [block_size, batch, ...]), hparams,
        keys [block_size]) -> (agent_state, metrics): block_size updates in a row, equal
        to as many `update` calls when agent_state's update count is a multiple of
        block_size, but free to skip work that `update` computes and discards
        (None: the loop calls `update` one by one)
    without_average(agent_state) -> agent_state whose `greedy` acts with the trained
        policy itself, for an agent whose `greedy` acts with an average of it (None: its
        `greedy` already acts with the trained policy); the periodic evaluation plays
        both on the same episodes
    replay_view(agent_state, hparams) -> what the replay samples the next update's batch
        with in place of hparams (DQN: an `NStepView` whose n-step horizon and discount
        are annealed with the update count; None: hparams)
    """

    init: Callable
    act: Callable
    greedy: Callable
    update: Callable
    exploration: Callable | None = None
    update_block: Callable | None = None
    block_size: int = 1
    without_average: Callable | None = None
    replay_view: Callable | None = None


def apply_lr(updates: PyTree, lr: chex.Array) -> PyTree:
    """Scale optimizer directions by -lr. The rate is an hparams leaf (sweepable), not a
    constant frozen into the optimizer."""
    return jax.tree.map(lambda u: -lr * u, updates)


def select_tree(pred: chex.Array, on_true: PyTree, on_false: PyTree) -> PyTree:
    """Leafwise `where(pred, on_true, on_false)`: a branch-free cond that vmaps."""
    return jax.tree.map(lambda a, b: jnp.where(pred, a, b), on_true, on_false)


def soft_update(target: PyTree, online: PyTree, tau: chex.Array) -> PyTree:
    """Polyak averaging: target <- tau * online + (1 - tau) * target, leaf by leaf; a
    leaf that is not floating (batch renorm's int32 step counts) is taken from `online`."""

    def one(t, o):
        return tau * o + (1.0 - tau) * t if jnp.issubdtype(o.dtype, jnp.floating) else o

    return jax.tree.map(one, target, online)
