"""Env sides: every lane's envs as the training loop (`loop.py`) sees them.

An `EnvSide` resets, exposes the obs to act on, and steps all lanes at once, returning
what the replay stores and which episodes ended. Two kinds: `jax_env_side` (a functional
`Env` such as MJX Hopper, vmapped over lanes, its state carried in the loop) and
`host_env_side` (stateful host envs behind one callback for all lanes; the loop carries
only the next obs and whether each starts a game).
"""

from collections.abc import Callable
from typing import NamedTuple

import chex
import jax
import jax.numpy as jnp
from flax import struct

from jaxrl_hb.core.trees import Transition
from jaxrl_hb.envs.base import Env, HostStep


class EpisodeEnds(NamedTuple):
    """What one vector step says about finished episodes, each [lanes, envs]."""

    done: chex.Array  # bool: an episode (the scored one: a whole game) ended here
    score: chex.Array  # float32: its return (0 where none ended)
    length: chex.Array  # int32: its length in env steps (0 where none ended)


class EnvSide(NamedTuple):
    """The envs of every lane, as the loop sees them.

    reset(keys [lanes]) -> carry, or None when the carry is made outside jit and handed
    to `init` (host envs reset on the host);
    obs(carry) -> obs [lanes, envs, ...] the agents act on;
    step(carry, actions [lanes, envs, ...]) -> (carry, item, EpisodeEnds), where `item`
    is what the replay stores for the step (leaves [lanes, envs, ...]).
    """

    reset: Callable | None
    obs: Callable
    step: Callable


def jax_env_side(env: Env) -> EnvSide:
    """A JAX env (auto-resetting `Env`) in every lane, vmapped; items are `Transition`s."""

    def step(env_state, actions):
        new_state = jax.vmap(env.step)(env_state, actions)
        item = Transition(
            obs=env_state.obs,
            action=actions,
            reward=new_state.reward,
            next_obs=new_state.final_obs,
            terminated=new_state.terminated,
        )
        done = jnp.logical_or(new_state.terminated, new_state.truncated)
        return (
            new_state,
            item,
            EpisodeEnds(done, new_state.finished_return, new_state.finished_length),
        )

    return EnvSide(reset=jax.vmap(env.reset), obs=lambda env_state: env_state.obs, step=step)


@struct.dataclass
class HostCarry:
    """What the loop keeps of host envs between steps (the games live on the host)."""

    obs: chex.Array  # [lanes, envs, *obs_shape]: what the agents act on next
    first: chex.Array  # bool [lanes, envs]: obs starts a new game


def host_env_side(
    host_step: Callable[[jax.Array], HostStep],
    num_lanes: int,
    envs_per_lane: int,
    to_item: Callable[[HostCarry, chex.Array, HostStep], object],
) -> EnvSide:
    """Host envs of every lane (`lanes * envs` of them) behind one `host_step` call per
    vector step; `to_item(carry, actions, out)` makes the replay item from the carry acted
    on and the step's HostStep (leaves [lanes, envs, ...]). The carry comes from a host
    reset outside jit (`reset=None`).
    """

    def split_lanes(x):
        return x.reshape((num_lanes, envs_per_lane) + x.shape[1:])

    def step(carry: HostCarry, actions: chex.Array):
        out = jax.tree.map(split_lanes, host_step(actions.reshape(-1)))
        item = to_item(carry, actions, out)
        ends = EpisodeEnds(out.game_over, out.game_score, out.game_length)
        return HostCarry(obs=out.obs, first=out.first), item, ends

    return EnvSide(reset=None, obs=lambda carry: carry.obs, step=step)
