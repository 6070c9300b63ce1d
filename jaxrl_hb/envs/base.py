"""The env protocols: `Env` (functional, JAX) and `HostEnv` (stateful, on the host).

An env is a frozen object of static settings with two pure methods,
`reset(key) -> EnvState` and `step(state, action) -> EnvState`, both batched over
`num_envs`. Episodes auto-reset inside `step`: `state.obs` is then the first obs of
the new episode, while `state.final_obs` keeps the true next obs of the step that
ended, which is what replay must store.
"""

from typing import Any, NamedTuple, Protocol

import chex
import jax
import jax.numpy as jnp
import numpy as np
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


class HostStep(NamedTuple):
    """One vector step of a host env as numpy arrays, leading axis [envs]."""

    obs: np.ndarray  # [envs, *obs_shape] obs_dtype: what the agent acts on next
    reward: np.ndarray  # float32 [envs]: unclipped reward of the step
    terminated: np.ndarray  # bool [envs]: a terminal for the agent (no bootstrap)
    truncated: np.ndarray  # bool [envs]: cut at a time limit (bootstrap)
    first: np.ndarray  # bool [envs]: obs is the first of a new game
    game_over: np.ndarray  # bool [envs]: a game (the scored episode) ended at this step
    game_score: np.ndarray  # float32 [envs]: its score (0 where none ended)
    game_length: np.ndarray  # int32 [envs]: its length in agent steps (0 where none)


class HostEnv(Protocol):
    """A batch of stateful envs stepped on the host (ALE), declaring its own step shapes.

    The host bridge (`host.py`) builds the callback's result shapes from `obs_shape` and
    `obs_dtype`, so it needs no knowledge of the game.
    """

    num_envs: int
    num_actions: int
    obs_shape: tuple[int, ...]  # one obs, without the env axis (e.g. a frame stack)
    obs_dtype: Any  # numpy dtype of obs

    def reset(self, seeds: np.ndarray) -> np.ndarray: ...

    def step(self, actions: np.ndarray) -> HostStep: ...

    def close(self) -> None: ...


def host_step_shapes(env: HostEnv) -> HostStep:
    """ShapeDtypeStructs of one HostStep of `env` (what the bridge's callback returns)."""
    n = (env.num_envs,)
    s = jax.ShapeDtypeStruct
    return HostStep(
        obs=s(n + tuple(env.obs_shape), env.obs_dtype),
        reward=s(n, jnp.float32),
        terminated=s(n, jnp.bool_),
        truncated=s(n, jnp.bool_),
        first=s(n, jnp.bool_),
        game_over=s(n, jnp.bool_),
        game_score=s(n, jnp.float32),
        game_length=s(n, jnp.int32),
    )
