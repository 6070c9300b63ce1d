"""Probe envs with known answers, for testing agents and the loop in seconds.

`ChainProbe`: a discrete chain MDP with exact Q* for DQN (below).
`ConstantRewardProbe`: obs are Gaussian noise (uninformative), reward is
`1 - penalty * |a - target|^2`, episodes never terminate and are truncated after
`max_episode_steps`. Its state keeps the last action taken (`physics`, [envs, action_dim];
zero after a reset), which is what its video frames draw. With bootstrapping through
truncation the optimal critic is Q*(s, a) = r(a) + gamma / (1 - gamma) (so 1 / (1 - gamma)
at the best action, or everywhere when penalty = 0), and the optimal policy is a = target.
"""

import dataclasses

import chex
import jax
import jax.numpy as jnp
import numpy as np

from jaxrl_hb.envs.base import EnvState, advance_episode_stats, zeros_like_episode_stats


@dataclasses.dataclass(frozen=True, eq=False)
class ConstantRewardProbe:
    num_envs: int
    obs_dim: int = 2
    action_dim: int = 1
    max_episode_steps: int = 20
    penalty: float = 0.0
    target: float = 0.5

    def _obs(self, key):
        return jax.random.normal(key, (self.num_envs, self.obs_dim))

    def reward(self, action: chex.Array) -> chex.Array:
        return 1.0 - self.penalty * jnp.sum(jnp.square(action - self.target), axis=-1)

    def reset(self, key: chex.PRNGKey) -> EnvState:
        key, obs_key = jax.random.split(key)
        obs = self._obs(obs_key)
        last_action = jnp.zeros((self.num_envs, self.action_dim), jnp.float32)
        return EnvState(
            physics=last_action,
            obs=obs,
            final_obs=obs,
            key=key,
            **zeros_like_episode_stats(self.num_envs),
        )

    def step(self, state: EnvState, action: chex.Array) -> EnvState:
        key, obs_key = jax.random.split(state.key)
        next_obs = self._obs(obs_key)
        terminated = jnp.zeros((self.num_envs,), bool)
        stats, _ = advance_episode_stats(
            state, self.reward(action), terminated, self.max_episode_steps
        )
        # Obs are i.i.d. noise, so the first obs of a new episode is just the next draw.
        last_action = jnp.asarray(action, jnp.float32).reshape(self.num_envs, self.action_dim)
        return EnvState(physics=last_action, obs=next_obs, final_obs=next_obs, key=key, **stats)


# Probe videos: one frame per step, a band per action dimension.
PROBE_BAND_HEIGHT, PROBE_FRAME_WIDTH = 16, 96
PROBE_FPS = 10.0


def render_probe_actions(actions, target: float) -> np.ndarray:
    """actions float [T, action_dim] in [-1, 1] -> uint8 RGB frames [T, 16 * action_dim, 96].

    Each frame draws, per action dimension, the target as a green column and the action as
    a red one on a dark band spanning [-1, 1]; where they meet the column is yellow, so a
    policy that has found the target shows one yellow column per band.
    """
    actions = np.clip(np.asarray(actions, np.float32), -1.0, 1.0)
    steps, dims = actions.shape
    width = PROBE_FRAME_WIDTH
    frames = np.full((steps, dims * PROBE_BAND_HEIGHT, width, 3), 24, np.uint8)

    def column(value):
        return np.rint((np.asarray(value) + 1.0) / 2.0 * (width - 1)).astype(int)

    target_x = int(column(min(max(target, -1.0), 1.0)))
    for dim in range(dims):
        rows = slice(dim * PROBE_BAND_HEIGHT + 2, (dim + 1) * PROBE_BAND_HEIGHT - 2)
        frames[:, rows, target_x, 1] = 255
        for t, x in enumerate(column(actions[:, dim])):
            frames[t, rows, x, 0] = 255
    return frames


@dataclasses.dataclass(frozen=True, eq=False)
class ChainProbe:
    """A chain of `length` states with discrete actions 0 (left) and 1 (right).

    Obs are one-hot states. Right from the last-but-one state reaches the goal: reward 1,
    terminated. Every other step gives 0. Episodes start in a uniformly random non-goal
    state, so every state is visited. Exact optimal values, for s in 0..length-2:
        Q*(s, right) = gamma ** (length - 2 - s)
        Q*(s, left)  = gamma * Q*(max(s - 1, 0), right)
    """

    num_envs: int
    length: int = 5
    max_episode_steps: int = 50
    num_actions: int = 2

    @property
    def obs_dim(self) -> int:
        return self.length

    def optimal_q(self, gamma: float):
        """[length - 1, 2] exact Q* of the non-goal states."""
        right = [gamma ** (self.length - 2 - s) for s in range(self.length - 1)]
        left = [gamma * right[max(s - 1, 0)] for s in range(self.length - 1)]
        return jnp.stack([jnp.array(left), jnp.array(right)], axis=1)

    def _start(self, key):
        return jax.random.randint(key, (self.num_envs,), 0, self.length - 1)

    def _obs(self, position):
        return jax.nn.one_hot(position, self.length)

    def reset(self, key: chex.PRNGKey) -> EnvState:
        key, start_key = jax.random.split(key)
        position = self._start(start_key)
        obs = self._obs(position)
        return EnvState(
            physics=position,
            obs=obs,
            final_obs=obs,
            key=key,
            **zeros_like_episode_stats(self.num_envs),
        )

    def step(self, state: EnvState, action: chex.Array) -> EnvState:
        key, start_key = jax.random.split(state.key)
        moved = jnp.clip(state.physics + jnp.where(action == 1, 1, -1), 0, self.length - 1)
        terminated = moved == self.length - 1
        reward = terminated.astype(jnp.float32)
        stats, done = advance_episode_stats(state, reward, terminated, self.max_episode_steps)
        position = jnp.where(done, self._start(start_key), moved)
        return EnvState(
            physics=position,
            obs=self._obs(position),
            final_obs=self._obs(moved),
            key=key,
            **stats,
        )
