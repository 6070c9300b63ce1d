"""Greedy rollouts of a JAX env: the evaluation (and video trace) of a trained agent.

`make_evaluate(env, agent)` runs one greedy episode per env of `env` inside one
`lax.scan` of `env.max_episode_steps` steps, so it compiles once and runs on device.
"""

from collections.abc import Callable

import jax
import jax.numpy as jnp

from jaxrl_hb.agent import Agent
from jaxrl_hb.envs.base import Env


def make_evaluate(env: Env, agent: Agent, record: Callable | None = None) -> Callable:
    """evaluate(agent_state, key) -> (returns [env.num_envs], lengths): one greedy episode
    per env, run for `env.max_episode_steps` steps; steps after an episode ends are ignored.

    With `record(env_state) -> pytree`, evaluate also returns the trace of what it gives
    for the state each action was taken in, stacked to [max_episode_steps, ...] (videos).
    """

    def evaluate(agent_state, key):
        def step(carry, _):
            env_state, running, total, length = carry
            trace = record(env_state) if record is not None else None
            action = agent.greedy(agent_state, env_state.obs)
            env_state = env.step(env_state, action)
            total = total + jnp.where(running, env_state.reward, 0.0)
            length = length + running.astype(jnp.int32)
            done = jnp.logical_or(env_state.terminated, env_state.truncated)
            return (env_state, jnp.logical_and(running, ~done), total, length), trace

        env_state = env.reset(key)
        running = jnp.ones((env.num_envs,), bool)
        zeros = jnp.zeros((env.num_envs,), jnp.float32)
        init = (env_state, running, zeros, jnp.zeros((env.num_envs,), jnp.int32))
        (_, _, total, length), trace = jax.lax.scan(step, init, None, length=env.max_episode_steps)
        return (total, length) if record is None else (total, length, trace)

    return evaluate
