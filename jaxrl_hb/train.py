"""The jitted training loop, algorithm-agnostic: it knows only Env, Agent and ReplayBuffer.

`make_train(...)` returns a `Trainer` of pure functions:
  init(key, hparams) -> TrainState
  run_chunk(train_state, hparams) -> (train_state, ChunkMetrics)
One chunk is a `lax.scan` over `steps_per_chunk` vector env steps; every step acts,
steps the envs, writes the transitions and (once `learning_starts` env steps are in)
does `updates_per_step` gradient updates. Python regains control between chunks for
logging and checkpoints; chunk shapes never change, so `run_chunk` compiles once.
"""

from collections.abc import Callable
from typing import NamedTuple

import chex
import jax
import jax.numpy as jnp
from flax import struct

from jaxrl_hb.agent import Agent
from jaxrl_hb.buffers import BufferState, ReplayBuffer
from jaxrl_hb.envs.base import Env, EnvState
from jaxrl_hb.types import PyTree, Transition


@struct.dataclass
class TrainState:
    agent: PyTree
    env: EnvState
    buffer: BufferState
    key: chex.PRNGKey
    env_steps: chex.Array  # int32 scalar: env steps taken, summed over envs


@struct.dataclass
class ChunkMetrics:
    """Per-chunk summaries (scalars; `[lanes]` when vmapped)."""

    env_steps: chex.Array  # env steps at the end of the chunk
    episodes: chex.Array  # episodes finished within the chunk
    episode_return: chex.Array  # mean return of those episodes (NaN if none finished)
    episode_length: chex.Array  # mean length of those episodes (NaN if none finished)
    updates: chex.Array  # gradient updates done within the chunk
    agent: dict  # mean of each agent metric over the chunk's updates (NaN if none)


class Trainer(NamedTuple):
    init: Callable[[chex.PRNGKey, PyTree], TrainState]
    # run_chunk(state, hparams, learn=True): learn (static) False compiles a warm-up chunk
    # with no updates, valid while no env step of the chunk reaches learning_starts.
    run_chunk: Callable[..., tuple[TrainState, ChunkMetrics]]


def zero_unlearned(values: chex.Array, learned: chex.Array) -> chex.Array:
    """Zero the (NaN) metrics of steps without updates; a NaN from a real update stays."""
    return jnp.where(learned > 0, values, 0.0)


def masked_mean(values: chex.Array, weights: chex.Array) -> chex.Array:
    total = jnp.sum(weights)
    return jnp.where(total > 0, jnp.sum(values * weights) / jnp.maximum(total, 1), jnp.nan)


def make_train(
    env: Env,
    agent: Agent,
    buffer: ReplayBuffer,
    steps_per_chunk: int,
    updates_per_step: int,
    memory_size_of: Callable[[PyTree], chex.Array | None] = lambda hparams: None,
) -> Trainer:
    """Compose env, agent and buffer into `init` and `run_chunk` (pure; jit/vmap-safe).

    memory_size_of(hparams) gives the live replay capacity (None: the allocated maximum).
    """

    def init(key: chex.PRNGKey, hparams: PyTree) -> TrainState:
        key, agent_key, env_key = jax.random.split(key, 3)
        return TrainState(
            agent=agent.init(agent_key, hparams),
            env=env.reset(env_key),
            buffer=buffer.init(memory_size_of(hparams)),
            key=key,
            env_steps=jnp.zeros((), jnp.int32),
        )

    # Updates go in blocks of the agent's block_size when they tile a step's updates: a
    # block computes only what it keeps (DDPG: the actor's step once per policy_delay).
    block = agent.block_size if agent.update_block is not None else 1
    if updates_per_step % block:
        block = 1

    def learn(agent_state, buffer_state, key, hparams):
        def sample(update_key):
            sample_key, agent_key = jax.random.split(update_key)
            return buffer.sample(buffer_state, sample_key), agent_key

        def one_update(agent_state, update_key):
            batch, agent_key = sample(update_key)
            return agent.update(agent_state, batch, hparams, agent_key)

        def one_block(agent_state, block_keys):
            batches, agent_keys = jax.vmap(sample)(block_keys)
            return agent.update_block(agent_state, batches, hparams, agent_keys)

        # The same per-update keys either way, so both paths see the same batches.
        keys = jax.random.split(key, updates_per_step)
        if block == 1:
            agent_state, metrics = jax.lax.scan(one_update, agent_state, keys)
        else:
            keys = keys.reshape(updates_per_step // block, block)
            agent_state, metrics = jax.lax.scan(one_block, agent_state, keys)
        return agent_state, jax.tree.map(jnp.mean, metrics)

    def skip_learning(agent_state, buffer_state, key, hparams):
        # NaN metrics named and shaped as the updates' own (traced abstractly, not run).
        _, shapes = jax.eval_shape(learn, agent_state, buffer_state, key, hparams)
        return agent_state, jax.tree.map(lambda s: jnp.full(s.shape, jnp.nan, s.dtype), shapes)

    def env_step(state: TrainState, hparams, may_learn: bool):
        key, act_key, learn_key = jax.random.split(state.key, 3)
        action = agent.act(state.agent, state.env.obs, act_key, hparams, state.env_steps)
        env_state = env.step(state.env, action)
        transition = Transition(
            obs=state.env.obs,
            action=action,
            reward=env_state.reward,
            next_obs=env_state.final_obs,
            terminated=env_state.terminated,
        )
        buffer_state = buffer.add(state.buffer, transition)
        env_steps = state.env_steps + env.num_envs
        learning = env_steps >= hparams.learning_starts
        if may_learn:
            agent_state, metrics = jax.lax.cond(
                learning, learn, skip_learning, state.agent, buffer_state, learn_key, hparams
            )
        else:  # a warm-up chunk: compiled without the updates a cond would still compute
            learning = jnp.zeros_like(learning)
            agent_state, metrics = skip_learning(state.agent, buffer_state, learn_key, hparams)
        new_state = TrainState(
            agent=agent_state, env=env_state, buffer=buffer_state, key=key, env_steps=env_steps
        )
        done = jnp.logical_or(env_state.terminated, env_state.truncated)
        step_out = (done, env_state.finished_return, env_state.finished_length, learning, metrics)
        return new_state, step_out

    def run_chunk(
        state: TrainState, hparams: PyTree, learn: bool = True
    ) -> tuple[TrainState, ChunkMetrics]:
        state, (done, returns, lengths, learning, metrics) = jax.lax.scan(
            lambda s, _: env_step(s, hparams, learn), state, None, length=steps_per_chunk
        )
        done_f = done.astype(jnp.float32)  # [steps, envs]
        learned = learning.astype(jnp.float32)  # [steps]
        chunk = ChunkMetrics(
            env_steps=state.env_steps,
            episodes=jnp.sum(done.astype(jnp.int32)),
            episode_return=masked_mean(returns, done_f),
            episode_length=masked_mean(lengths.astype(jnp.float32), done_f),
            updates=jnp.sum(learning.astype(jnp.int32)) * updates_per_step,
            agent={k: masked_mean(zero_unlearned(v, learned), learned) for k, v in metrics.items()},
        )
        return state, chunk

    return Trainer(init=init, run_chunk=run_chunk)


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
