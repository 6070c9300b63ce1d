"""Greedy rollouts of a JAX env: the evaluation (and video trace) of a trained agent.

`make_evaluate(env, agent)` runs one greedy episode per env of `env` inside one
`lax.while_loop` that stops when the last of them ends (at most `env.max_episode_steps`
steps), so it compiles once, runs on device, and spends no physics on finished episodes.
"""

from collections.abc import Callable

import jax
import jax.numpy as jnp

from jaxrl_hb.core.agent import Agent
from jaxrl_hb.envs.base import Env


def greedy_step(env: Env, agent: Agent, agent_state, carry):
    """One greedy step of every env. carry: (env_state, running [envs] bool, total
    [envs] float32, length [envs] int32); an env whose episode has ended keeps stepping
    (the batch is one array) but adds nothing to its total or length."""
    env_state, running, total, length = carry
    action = agent.greedy(agent_state, env_state.obs)
    env_state = env.step(env_state, action)
    total = total + jnp.where(running, env_state.reward, 0.0)
    length = length + running.astype(jnp.int32)
    done = jnp.logical_or(env_state.terminated, env_state.truncated)
    return env_state, jnp.logical_and(running, ~done), total, length


def first_carry(env: Env, key):
    """The carry of `greedy_step` at the start: fresh episodes, all running, nothing
    scored yet."""
    zeros = jnp.zeros((env.num_envs,), jnp.float32)
    running = jnp.ones((env.num_envs,), bool)
    return env.reset(key), running, zeros, jnp.zeros((env.num_envs,), jnp.int32)


def greedy_episodes(env: Env, agent: Agent, agent_state, key):
    """(returns [envs], lengths [envs], steps): one greedy episode per env, stepped until
    none is running or `env.max_episode_steps` have passed; `steps` is how many were run,
    max(lengths).

    Why a while loop: early in training every Hopper episode ends within ~100 steps, and a
    fixed-length scan would step the physics of finished episodes up to 1000 steps.
    Under a vmap over lanes it runs until the last lane's last episode ends.
    """

    def unfinished(loop):
        steps, (_, running, _, _) = loop
        return jnp.logical_and(steps < env.max_episode_steps, running.any())

    def step(loop):
        steps, carry = loop
        return steps + 1, greedy_step(env, agent, agent_state, carry)

    steps, (_, _, total, length) = jax.lax.while_loop(
        unfinished, step, (jnp.int32(0), first_carry(env, key))
    )
    return total, length, steps


def make_evaluate(env: Env, agent: Agent, record: Callable | None = None) -> Callable:
    """evaluate(agent_state, key) -> (returns [env.num_envs], lengths): one greedy episode
    per env (`greedy_episodes`); steps after an episode ends are ignored.

    With `record(env_state) -> pytree`, evaluate also returns the trace of what it gives
    for the state each action was taken in, stacked to [max_episode_steps, ...] (videos);
    that trace has a fixed length, so this form runs all `max_episode_steps` steps.
    """
    if record is None:

        def evaluate(agent_state, key):
            total, length, _ = greedy_episodes(env, agent, agent_state, key)
            return total, length

        return evaluate

    def evaluate_and_record(agent_state, key):
        def step(carry, _):
            return greedy_step(env, agent, agent_state, carry), record(carry[0])

        (_, _, total, length), trace = jax.lax.scan(
            step, first_carry(env, key), None, length=env.max_episode_steps
        )
        return total, length, trace

    return evaluate_and_record
