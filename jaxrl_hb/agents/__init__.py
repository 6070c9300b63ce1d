"""Agents as NamedTuples of pure functions (`init`, `act`, `greedy`, `update`)."""

from collections.abc import Callable
from typing import NamedTuple


class Agent(NamedTuple):
    """What the training loop needs from an agent; hparams are array leaves (sweepable).

    init(key, hparams) -> agent_state
    act(agent_state, obs [envs, obs_dim], key, hparams, env_step) -> action [envs, ...]
    greedy(agent_state, obs [envs, obs_dim]) -> action [envs, ...]
    update(agent_state, batch (Transition, leaves [batch, ...]), hparams, key)
        -> (agent_state, metrics: dict of scalars)
    exploration(hparams, env_step) -> scalar, logged as "epsilon" (None: nothing logged)
    """

    init: Callable
    act: Callable
    greedy: Callable
    update: Callable
    metric_names: tuple[str, ...]
    exploration: Callable | None = None
