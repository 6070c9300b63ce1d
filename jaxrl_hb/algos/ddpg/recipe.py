"""DDPG's recipe: the config's pure-JAX env (`envs.registry`: an MJX v5 env, a brax env,
or the probe), the uniform device replay and the agent, wired to the jitted loop
(`loop.py`) as a laned `Runtime`, plus its `Policy` and memory estimate.
"""

from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxrl_hb.algos.base import Policy, Runtime
from jaxrl_hb.algos.ddpg.agent import make_ddpg
from jaxrl_hb.algos.ddpg.config import env_steps_per_chunk, to_hparams
from jaxrl_hb.core.agent import Agent
from jaxrl_hb.core.sharding import describe, lane_sharding
from jaxrl_hb.core.trees import tree_nbytes
from jaxrl_hb.engine.loop import Loop, make_jax_env_loop
from jaxrl_hb.engine.rollout import make_evaluate
from jaxrl_hb.envs.base import Env
from jaxrl_hb.envs.registry import ENVS, JaxEnvEntry
from jaxrl_hb.replay.uniform import (
    ReplayBuffer,
    buffer_nbytes,
    example_transition,
    make_uniform_buffer,
)


class Components(NamedTuple):
    env: Env
    eval_env: Env
    agent: Agent
    buffer: ReplayBuffer
    trainer: Loop
    evaluate: callable
    hparams: object


def env_entry(config) -> JaxEnvEntry:
    """The registry entry of the config's env (`validate` has checked it is DDPG's)."""
    return ENVS[config.env]


def make_env(config, num_envs: int) -> Env:
    return env_entry(config).make(num_envs, config)


def replay_nbytes(config) -> int:
    """Replay memory (one lane) the config will allocate, known without building the env."""
    entry = env_entry(config)
    example = jax.eval_shape(lambda: example_transition(entry.obs_dim, entry.action_dim))
    return buffer_nbytes(config.memory_size, example)


def env_nbytes(config, num_lanes: int) -> int:
    """Env state of every lane's training envs plus the eval envs, from shapes only."""
    # The env and its key are made inside eval_shape too: outside, the model's constants
    # and the seeding would be eager ops, each compiled and run.
    per_env = tree_nbytes(
        jax.eval_shape(lambda: make_env(config, 1).reset(jax.random.key(config.seed)))
    )
    return per_env * num_lanes * (config.num_envs + config.eval_episodes)


def memory_settings(config) -> dict[str, str]:
    """The flags behind each part of the memory estimate: the ones to lower."""
    return {
        "replay": f"memory-size={config.memory_size}",
        "agent": f"actor-hidden={config.actor_hidden}, critic-hidden={config.critic_hidden}",
        "env": f"num-envs={config.num_envs}",
    }


def build_agent(config) -> Agent:
    """DDPG with the config's network sizes, on its env's shapes (no state is built)."""
    entry = env_entry(config)
    return make_ddpg(
        entry.obs_dim,
        entry.action_dim,
        config.actor_hidden,
        config.critic_hidden,
        config.critic_layer_norm,
        num_critics=2 if config.twin_critics else 1,
        policy_delay=config.policy_delay,
        batch_renorm=config.batch_renorm,
        batch_renorm_momentum=config.batch_renorm_momentum,
        batch_renorm_warmup=config.batch_renorm_warmup,
        adam_beta1=config.adam_beta1,
        weight_norm=config.weight_norm,
        actor_average_tau=config.actor_average_tau,
        hyperspherical=config.hyperspherical,
    )


def build_policy(config, lanes: list) -> Policy:
    """Greedy evaluation and video of DDPG lanes on their own eval envs."""
    agent = build_agent(config)
    eval_env = make_env(config, config.eval_episodes)
    return laned_policy(agent, eval_env, config, lane_sharding(len(lanes)))


def laned_policy(agent: Agent, eval_env: Env, config, sharding) -> Policy:
    """The laned Policy of `agent` on `eval_env` (one greedy episode per eval env and
    lane), lanes per `sharding`. Its evaluation also films each lane's first episode
    (`rollout.greedy_episodes`), so `record` runs the evaluation's compiled program
    instead of compiling one of its own (~20 s of XLA for an MJX env on CPU)."""
    entry = env_entry(config)
    one_lane = make_evaluate(eval_env, agent, film=entry.trace)
    laned = jax.jit(jax.vmap(one_lane), in_shardings=sharding, out_shardings=sharding)

    def evaluate(agent_state, keys):
        returns, lengths, _ = laned(*place(agent_state, keys))
        return returns, lengths

    def place(agent_state, keys):
        """The inputs placed by the lane sharding in a one-process run, where `record`
        places its own the same way: the sharding is part of an array's type, so one
        placed otherwise (a host copy of the state) would compile the program again. A
        multi-process run's state is already global (device_put cannot place onto
        other processes' devices), and its leader films in a program of its own."""
        if jax.process_count() > 1:
            return agent_state, keys
        return jax.device_put((agent_state, keys), sharding)

    return Policy(
        agent=agent,
        evaluate=evaluate,
        record=make_recorder(laned, place, one_lane, eval_env, entry),
    )


def make_recorder(
    laned: Callable, place: Callable, one_lane: Callable, eval_env: Env, entry
) -> Callable:
    """record(agent_state [lanes], lane, key) -> EpisodeVideo of the greedy episode of
    `lane` that its evaluation under `key` scores first: that env's film of every state
    acted in, drawn by the env entry's `render`.

    Every lane is evaluated with `key` by the evaluation's own program (`laned`, its
    inputs placed by `place` as the evaluation places its own, so it is reused). The
    leader of a multi-process run films alone, from its host copy of the agent state,
    so it runs one lane in a program of its own: the laned one spans every process.
    """
    from jaxrl_hb.store.video import EpisodeVideo

    single = jax.jit(one_lane)

    def record(agent_state, lane: int, key) -> EpisodeVideo:
        if jax.process_count() == 1:
            num_lanes = jax.tree.leaves(agent_state)[0].shape[0]
            keys = jax.random.wrap_key_data(
                jnp.broadcast_to(
                    jax.random.key_data(key), (num_lanes, *jax.random.key_data(key).shape)
                )
            )
            total, length, tape = jax.device_get(laned(*place(agent_state, keys)))
            total, length, tape = total[lane], length[lane], jax.tree.map(lambda x: x[lane], tape)
        else:
            one = jax.tree.map(lambda x: x[lane], agent_state)
            total, length, tape = jax.device_get(single(one, key))
        steps = int(length[0])
        frames, fps = entry.render(eval_env, tape, steps)
        return EpisodeVideo(frames=frames, fps=fps, score=float(total[0]), length=steps)

    return record


def build_runtime(config, lanes: list) -> Runtime:
    """The laned runtime of DDPG on its env (`config`: the static shared settings)."""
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
        policy=laned_policy(parts.agent, parts.eval_env, config, sharding),
        reattach=lambda state: state,
        close=lambda: None,
        description=f"{config.num_envs} {config.env} envs per lane (JAX), "
        f"{config.updates_per_step} updates per vector step, {describe(sharding)}",
    )


def build(config, num_lanes: int = 1) -> Components:
    """Everything a DDPG run is made of, for `num_lanes` lanes (the loop is laned)."""
    env = make_env(config, config.num_envs)
    eval_env = make_env(config, config.eval_episodes)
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
