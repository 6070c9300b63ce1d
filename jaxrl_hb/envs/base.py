"""The functional env protocol every jaxrl_hb env follows.

An env is a frozen object of static settings with two pure methods,
`reset(key) -> EnvState` and `step(state, action) -> EnvState`, both batched over
`num_envs`. Episodes auto-reset inside `step`: `state.obs` is then the first obs of
the new episode, while `state.final_obs` keeps the true next obs of the step that
ended, which is what replay must store.
"""

from typing import Any, Protocol

import chex
import jax.numpy as jnp
from flax import struct


@struct.dataclass
class EnvState:
    """Batched env state after a reset or a step. Shapes are `[envs, ...]`."""

    physics: Any  # env-specific pytree (e.g. mjx.Data batched over envs)
    obs: chex.Array  # [envs, obs_dim] obs the agent acts on next
    final_obs: chex.Array  # [envs, obs_dim] true next obs of the last step (pre-reset)
    reward: chex.Array  # [envs] reward of the last step
    terminated: chex.Array  # [envs] bool: last step hit a terminal state
    truncated: chex.Array  # [envs] bool: last step hit the time limit (bootstrap through it)
    episode_return: chex.Array  # [envs] running return of the episode in flight
    episode_length: chex.Array  # [envs] int32 running length of the episode in flight
    finished_return: chex.Array  # [envs] return of the episode that ended at this step (else 0)
    finished_length: chex.Array  # [envs] int32 length of the episode that ended at this step
    key: chex.PRNGKey  # drives reset noise of the episodes to come


class Env(Protocol):
    """What the training loop needs from an env."""

    num_envs: int
    obs_dim: int
    action_dim: int
    max_episode_steps: int

    def reset(self, key: chex.PRNGKey) -> EnvState: ...

    def step(self, state: EnvState, action: chex.Array) -> EnvState: ...


def zeros_like_episode_stats(num_envs: int) -> dict:
    """The episode-bookkeeping fields of a freshly reset `EnvState`."""
    zero_f = jnp.zeros((num_envs,), jnp.float32)
    zero_i = jnp.zeros((num_envs,), jnp.int32)
    false = jnp.zeros((num_envs,), bool)
    return dict(
        reward=zero_f,
        terminated=false,
        truncated=false,
        episode_return=zero_f,
        episode_length=zero_i,
        finished_return=zero_f,
        finished_length=zero_i,
    )


def advance_episode_stats(
    state: EnvState, reward: chex.Array, terminated: chex.Array, max_episode_steps: int
) -> dict:
    """Episode bookkeeping shared by all envs: running return/length, truncation, finish.

    Returns the fields of the next `EnvState` (except physics/obs/key) and `done`
    ([envs] bool), which tells the env where to auto-reset.
    """
    episode_return = state.episode_return + reward
    episode_length = state.episode_length + 1
    truncated = jnp.logical_and(episode_length >= max_episode_steps, ~terminated)
    done = jnp.logical_or(terminated, truncated)
    stats = dict(
        reward=reward,
        terminated=terminated,
        truncated=truncated,
        episode_return=jnp.where(done, 0.0, episode_return),
        episode_length=jnp.where(done, 0, episode_length),
        finished_return=jnp.where(done, episode_return, 0.0),
        finished_length=jnp.where(done, episode_length, 0),
    )
    return stats, done
