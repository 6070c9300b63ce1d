"""DDPG's recipe: MJX Hopper envs, the uniform device replay and the agent, wired to the
jitted loop (`loop.py`) as a laned `Runtime`, plus its `Policy` and memory estimate.
"""

from collections.abc import Callable
from typing import NamedTuple

import jax

from jaxrl_hb.algos.base import Policy, Runtime
from jaxrl_hb.algos.ddpg.agent import make_ddpg
from jaxrl_hb.algos.ddpg.config import env_steps_per_chunk, to_hparams
from jaxrl_hb.core.agent import Agent
from jaxrl_hb.core.sharding import describe, lane_sharding
from jaxrl_hb.core.trees import tree_nbytes
from jaxrl_hb.engine.loop import Loop, make_jax_env_loop
from jaxrl_hb.engine.rollout import make_evaluate
from jaxrl_hb.envs.hopper import HopperMJX
from jaxrl_hb.replay.uniform import (
    ReplayBuffer,
    buffer_nbytes,
    example_transition,
    make_uniform_buffer,
)

OBS_DIM, ACTION_DIM = HopperMJX.obs_dim, HopperMJX.action_dim


class Components(NamedTuple):
    env: HopperMJX
    eval_env: HopperMJX
    agent: Agent
    buffer: ReplayBuffer
    trainer: Loop
    evaluate: callable
    hparams: object


def replay_nbytes(config) -> int:
    """Replay memory (one lane) the config will allocate, known without building the env."""
    return buffer_nbytes(config.memory_size, example_transition(OBS_DIM, ACTION_DIM))


def env_nbytes(config, num_lanes: int) -> int:
    """Env state of every lane's training envs plus the eval envs, from shapes only."""
    key = jax.random.key(config.seed)  # eval_shape reads only its shape: no values are drawn
    per_env = tree_nbytes(jax.eval_shape(HopperMJX(num_envs=1).reset, key))
    return per_env * num_lanes * (config.num_envs + config.eval_episodes)


def memory_settings(config) -> dict[str, str]:
    """The flags behind each part of the memory estimate: the ones to lower."""
    return {
        "replay": f"memory-size={config.memory_size}",
        "agent": f"actor-hidden={config.actor_hidden}, critic-hidden={config.critic_hidden}",
        "env": f"num-envs={config.num_envs}",
    }


def build_agent(config) -> Agent:
    """DDPG with the config's network sizes, on Hopper's shapes (no state is built)."""
    return make_ddpg(
        OBS_DIM,
        ACTION_DIM,
        config.actor_hidden,
        config.critic_hidden,
        config.critic_layer_norm,
        num_critics=2 if config.twin_critics else 1,
        policy_delay=config.policy_delay,
        batch_renorm=config.batch_renorm,
        batch_renorm_momentum=config.batch_renorm_momentum,
        batch_renorm_warmup=config.batch_renorm_warmup,
        adam_beta1=config.adam_beta1,
    )


def build_policy(config, lanes: list) -> Policy:
    """Greedy evaluation and video of DDPG lanes on their own MJX Hopper envs."""
    agent = build_agent(config)
    eval_env = HopperMJX(num_envs=config.eval_episodes, physics=config.physics)
    return hopper_policy(agent, make_evaluate(eval_env, agent), config, lane_sharding(len(lanes)))


def hopper_policy(agent: Agent, evaluate: Callable, config, sharding) -> Policy:
    """The laned Policy around one-lane `evaluate(agent_state, key)`, lanes per `sharding`."""
    return Policy(
        agent=agent,
        evaluate=jax.jit(jax.vmap(evaluate), in_shardings=sharding, out_shardings=sharding),
        record=make_hopper_recorder(agent, config),
    )


def make_hopper_recorder(agent: Agent, config) -> Callable:
    """record(agent_state [lanes], lane, key) -> EpisodeVideo of one greedy Hopper episode."""
    from jaxrl_hb.store.video import HOPPER_FRAME_STRIDE, EpisodeVideo, render_hopper

    env = HopperMJX(num_envs=1, physics=config.physics)
    rollout = jax.jit(make_evaluate(env, agent, record=lambda state: state.physics.qpos))

    def record(agent_state, lane: int, key) -> EpisodeVideo:
        one_lane = jax.tree.map(lambda x: x[lane], agent_state)
        total, length, qpos = jax.device_get(rollout(one_lane, key))
        steps = int(length[0])
        frames = render_hopper(env.mj_model, qpos[:steps, 0][::HOPPER_FRAME_STRIDE])
        fps = 1.0 / (env.dt * HOPPER_FRAME_STRIDE)
        return EpisodeVideo(frames=frames, fps=fps, score=float(total[0]), length=steps)

    return record


def build_runtime(config, lanes: list) -> Runtime:
    """The laned runtime of DDPG on MJX Hopper (`config`: the static shared settings)."""
    parts = build(config, len(lanes))
    # Every state leaf, hparam and key has a leading [lanes] axis: one sharding fits all.
    sharding = lane_sharding(len(lanes))
    chunk_fns = {
        learn: jax.jit(
            lambda s, hp, learn=learn: parts.trainer.run_chunk(s, hp, learn),
            donate_argnums=0,
            in_shardings=sharding,
            out_shardings=sharding,
        )
        for learn in (False, True)
    }
    first_update_step = min(lane.learning_starts for lane in lanes)

    def run_chunk(state, hparams):
        # Warm-up chunks (no lane reaches learning_starts in them) compile without updates.
        # Every lane has taken the same steps; read this process's shard (in a multi-host
        # run the whole array is not addressable here).
        steps = state.env_steps.addressable_shards[0].data
        chunk_end = int(jax.device_get(steps).max()) + env_steps_per_chunk(config)
        return chunk_fns[chunk_end >= first_update_step](state, hparams)

    return Runtime(
        init=jax.jit(parts.trainer.init, in_shardings=sharding, out_shardings=sharding),
        run_chunk=run_chunk,
        policy=hopper_policy(parts.agent, parts.evaluate, config, sharding),
        reattach=lambda state: state,
        close=lambda: None,
        description=f"{config.num_envs} MJX envs per lane, "
        f"{config.updates_per_step} updates per vector step, {describe(sharding)}",
    )


def build(config, num_lanes: int = 1) -> Components:
    """Everything a DDPG run is made of, for `num_lanes` lanes (the loop is laned)."""
    env = HopperMJX(num_envs=config.num_envs, physics=config.physics)
    eval_env = HopperMJX(num_envs=config.eval_episodes, physics=config.physics)
    agent = build_agent(config)
    buffer = make_uniform_buffer(
        config.memory_size,
        config.batch_size,
        config.num_envs,
        example_transition(env.obs_dim, env.action_dim),
    )
    trainer = make_jax_env_loop(
        env,
        agent,
        buffer,
        config.periods_per_chunk,
        config.updates_per_step,
        num_lanes,
        memory_size_of=lambda hparams: hparams.memory_size,  # per-lane ring size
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
