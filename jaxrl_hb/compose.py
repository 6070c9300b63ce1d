"""Composition: pick the env, agent and buffer a config names and wire them to the loop.

The one place that knows concrete classes; `train.py` and `train_host.py` see only the
protocols. `build_runtime(config, lanes)` gives `run.py` the same laned interface for
both algorithms (`Runtime`); `build(config)` is DDPG's single-lane parts.
"""

from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxrl_hb.agents import Agent
from jaxrl_hb.agents.ddpg import make_ddpg
from jaxrl_hb.buffers import ReplayBuffer, buffer_nbytes, make_uniform_buffer
from jaxrl_hb.config import RunConfig, to_hparams
from jaxrl_hb.envs.hopper import HopperMJX
from jaxrl_hb.train import Trainer, make_evaluate, make_train
from jaxrl_hb.types import Transition


class Runtime(NamedTuple):
    """What `run.py` drives; every state leaf and result has a leading [lanes] axis.

    init(keys, hparams) -> state; run_chunk(state, hparams) -> (state, ChunkMetrics);
    evaluate(agent_state, keys) -> (returns [lanes, episodes], lengths);
    reattach(state) -> state after a restore (host envs restart their games);
    close() releases host envs.
    """

    init: Callable
    run_chunk: Callable
    evaluate: Callable
    reattach: Callable
    close: Callable
    description: str  # one line for the start of the run


class Components(NamedTuple):
    env: HopperMJX
    eval_env: HopperMJX
    agent: Agent
    buffer: ReplayBuffer
    trainer: Trainer
    evaluate: callable
    hparams: object


def example_transition(obs_dim: int, action_dim: int) -> Transition:
    """One float32 transition (no leading axis): the replay layout for MLP agents."""
    return Transition(
        obs=jnp.zeros((obs_dim,), jnp.float32),
        action=jnp.zeros((action_dim,), jnp.float32),
        reward=jnp.zeros((), jnp.float32),
        next_obs=jnp.zeros((obs_dim,), jnp.float32),
        terminated=jnp.zeros((), bool),
    )


def replay_nbytes(config: RunConfig) -> int:
    """Replay memory (one lane) the config will allocate, known without building the env."""
    if config.algo == "dqn":
        from jaxrl_hb.frame_replay import frame_buffer_nbytes

        return frame_buffer_nbytes(config.memory_size, config.num_envs)
    example = example_transition(HopperMJX.obs_dim, HopperMJX.action_dim)
    return buffer_nbytes(config.memory_size, example)


def stack_lanes(lanes: list[RunConfig]):
    """Per-lane hparams stacked into [lanes] leaves."""
    return jax.tree.map(lambda *x: jnp.stack(x), *[to_hparams(lane) for lane in lanes])


def build_runtime(config: RunConfig, lanes: list[RunConfig]) -> Runtime:
    """The laned runtime of `config`'s algorithm (`config`: the static shared settings)."""
    if config.algo == "dqn":
        from jaxrl_hb.compose_dqn import build_dqn_runtime

        return build_dqn_runtime(config, lanes)
    parts = build(config)
    return Runtime(
        init=jax.jit(jax.vmap(parts.trainer.init)),
        run_chunk=jax.jit(jax.vmap(parts.trainer.run_chunk), donate_argnums=0),
        evaluate=jax.jit(jax.vmap(parts.evaluate)),
        reattach=lambda state: state,
        close=lambda: None,
        description=f"{config.num_envs} MJX envs per lane, "
        f"{config.updates_per_step} updates per vector step",
    )


def build(config: RunConfig) -> Components:
    env = HopperMJX(num_envs=config.num_envs, physics=config.physics)
    eval_env = HopperMJX(num_envs=config.eval_episodes, physics=config.physics)
    agent = make_ddpg(
        env.obs_dim,
        env.action_dim,
        config.actor_hidden,
        config.critic_hidden,
        config.critic_layer_norm,
        num_critics=2 if config.twin_critics else 1,
    )
    buffer = make_uniform_buffer(
        config.memory_size,
        config.batch_size,
        config.num_envs,
        example_transition(env.obs_dim, env.action_dim),
    )
    trainer = make_train(
        env,
        agent,
        buffer,
        config.steps_per_chunk,
        config.updates_per_step,
        capacity_of=lambda hparams: hparams.memory_size,  # per-lane ring size
    )
    return Components(
        env=env,
        eval_env=eval_env,
        agent=agent,
        buffer=buffer,
        trainer=trainer,
        evaluate=make_evaluate(eval_env, agent),
        hparams=to_hparams(config),
    )
