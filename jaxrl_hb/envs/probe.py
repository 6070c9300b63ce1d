"""Probe envs with known answers, for testing agents and the loop in seconds.

`ConstantRewardProbe`: obs are Gaussian noise (uninformative), reward is
`1 - penalty * |a - target|^2`, episodes never terminate and are truncated after
`max_episode_steps`. With bootstrapping through truncation the optimal critic is
Q*(s, a) = r(a) + gamma / (1 - gamma) (so 1 / (1 - gamma) at the best action, or
everywhere when penalty = 0), and the optimal policy is a = target.
"""

import dataclasses

import chex
import jax
import jax.numpy as jnp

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
        return EnvState(
            physics=(), obs=obs, final_obs=obs, key=key, **zeros_like_episode_stats(self.num_envs)
        )

    def step(self, state: EnvState, action: chex.Array) -> EnvState:
        key, obs_key = jax.random.split(state.key)
        next_obs = self._obs(obs_key)
        terminated = jnp.zeros((self.num_envs,), bool)
        stats, _ = advance_episode_stats(
            state, self.reward(action), terminated, self.max_episode_steps
        )
        # Obs are i.i.d. noise, so the first obs of a new episode is just the next draw.
        return EnvState(physics=(), obs=next_obs, final_obs=next_obs, key=key, **stats)
