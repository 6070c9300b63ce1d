"""Composition: pick the env, agent and buffer a config names and wire them to the loop.

The one place that knows concrete classes; `train.py` and `train_host.py` see only the
protocols. `build_runtime(config, lanes)` gives `run.py` the same laned interface for
both algorithms (`Runtime`); `build(config)` is DDPG's single-lane parts.
"""

from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxrl_hb.agents import Agent
from jaxrl_hb.agents.ddpg import make_ddpg
from jaxrl_hb.buffers import ReplayBuffer, buffer_nbytes, make_uniform_buffer
from jaxrl_hb.config import RunConfig, to_hparams
from jaxrl_hb.envs.hopper import HopperMJX
from jaxrl_hb.sharding import describe, lane_sharding
from jaxrl_hb.train import Trainer, make_evaluate, make_train
from jaxrl_hb.types import Transition


class Policy(NamedTuple):
    """A trained agent's evaluation side, built without any training state.

    evaluate(agent_state, keys) -> (returns [lanes, episodes], lengths): greedy episodes;
    record(agent_state, lane, key) -> video.EpisodeVideo of one greedy episode of `lane`.
    agent_state and keys have a leading [lanes] axis.
    """

    agent: Agent
    evaluate: Callable
    record: Callable


class Runtime(NamedTuple):
    """What `run.py` drives; every state leaf and result has a leading [lanes] axis.

    init(keys, hparams) -> state; run_chunk(state, hparams) -> (state, ChunkMetrics);
    policy: evaluation and videos (`Policy`);
    reattach(state) -> state after a restore (host envs restart their games);
    close() releases host envs.
    """

    init: Callable
    run_chunk: Callable
    policy: Policy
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


def lane_keys(lanes: list[RunConfig]) -> tuple[jax.Array, jax.Array]:
    """(train_keys, eval_keys), each [lanes]: both derived from the lane's seed only, so a
    lane trains the same in any sweep and `jaxrl_hb.evaluate` repeats the final eval."""
    keys = [jax.random.split(jax.random.key(lane.seed)) for lane in lanes]
    return jnp.stack([k[0] for k in keys]), jnp.stack([k[1] for k in keys])


def tree_nbytes(tree) -> int:
    """Bytes of every array (or ShapeDtypeStruct) leaf of a pytree."""
    return sum(
        int(np.prod(leaf.shape)) * np.dtype(leaf.dtype).itemsize
        for leaf in jax.tree.leaves(tree)
        if not jnp.issubdtype(leaf.dtype, jax.dtypes.prng_key)
    )


def agent_nbytes(config: RunConfig) -> int:
    """One lane's agent state (params, target params, optimizer state), from shapes only."""
    agent = build_policy_agent(config)
    key = jax.random.key(config.seed)  # eval_shape reads only its shape: no values are drawn
    return tree_nbytes(jax.eval_shape(agent.init, key, to_hparams(config)))


def env_nbytes(config: RunConfig, num_lanes: int) -> int:
    """Env state of every lane's training envs plus the eval envs, from shapes only."""
    if config.algo == "dqn":
        from jaxrl_hb.envs.atari import ALE_BASE_BYTES, ALE_BYTES_PER_ENV

        games = num_lanes * (config.num_envs + config.eval_episodes)
        return ALE_BASE_BYTES + ALE_BYTES_PER_ENV * games
    key = jax.random.key(config.seed)  # shape only, as above
    per_env = tree_nbytes(jax.eval_shape(HopperMJX(num_envs=1).reset, key))
    return per_env * num_lanes * (config.num_envs + config.eval_episodes)


def memory_estimate(config: RunConfig, num_lanes: int) -> dict[str, int]:
    """Bytes the run's state will take, by part (replay, agent, env), before allocating.

    XLA's temporaries (activations of one batch) are not counted: they are small next to
    these for the batch sizes used here.
    """
    return {
        "replay": replay_nbytes(config) * num_lanes,
        "agent": agent_nbytes(config) * num_lanes,
        "env": env_nbytes(config, num_lanes),
    }


def build_policy_agent(config: RunConfig) -> Agent:
    """The agent of `config`'s algorithm, with its network sizes (no state is built)."""
    if config.algo == "dqn":
        from jaxrl_hb.compose_dqn import make_dqn_agent

        return make_dqn_agent(config)
    return make_ddpg(
        HopperMJX.obs_dim,
        HopperMJX.action_dim,
        config.actor_hidden,
        config.critic_hidden,
        config.critic_layer_norm,
        num_critics=2 if config.twin_critics else 1,
        policy_delay=config.policy_delay,
    )


def build_policy(config: RunConfig, lanes: list[RunConfig]) -> Policy:
    """Evaluation and video of `config`'s algorithm, with no training state or envs."""
    if config.algo == "dqn":
        from jaxrl_hb.compose_dqn import build_dqn_policy

        return build_dqn_policy(config, lanes)
    agent = build_policy_agent(config)
    eval_env = HopperMJX(num_envs=config.eval_episodes, physics=config.physics)
    return hopper_policy(agent, make_evaluate(eval_env, agent), config, lane_sharding(len(lanes)))


def hopper_policy(agent: Agent, evaluate: Callable, config: RunConfig, sharding) -> Policy:
    """The laned Policy around one-lane `evaluate(agent_state, key)`, lanes per `sharding`."""
    return Policy(
        agent=agent,
        evaluate=jax.jit(jax.vmap(evaluate), in_shardings=sharding, out_shardings=sharding),
        record=make_hopper_recorder(agent, config),
    )


def make_hopper_recorder(agent: Agent, config: RunConfig) -> Callable:
    """record(agent_state [lanes], lane, key) -> EpisodeVideo of one greedy Hopper episode."""
    from jaxrl_hb.video import HOPPER_FRAME_STRIDE, EpisodeVideo, render_hopper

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


def build_runtime(config: RunConfig, lanes: list[RunConfig]) -> Runtime:
    """The laned runtime of `config`'s algorithm (`config`: the static shared settings)."""
    if config.algo == "dqn":
        from jaxrl_hb.compose_dqn import build_dqn_runtime

        return build_dqn_runtime(config, lanes)
    parts = build(config)
    # Every state leaf, hparam and key has a leading [lanes] axis: one sharding fits all.
    sharding = lane_sharding(len(lanes))
    chunk_fns = {
        learn: jax.jit(
            jax.vmap(lambda s, hp, learn=learn: parts.trainer.run_chunk(s, hp, learn)),
            donate_argnums=0,
            in_shardings=sharding,
            out_shardings=sharding,
        )
        for learn in (False, True)
    }
    first_update_step = min(lane.learning_starts for lane in lanes)

    def run_chunk(state, hparams):
        # Warm-up chunks (no lane reaches learning_starts in them) compile without updates.
        chunk_end = int(jax.device_get(state.env_steps).max()) + config.env_steps_per_chunk
        return chunk_fns[chunk_end >= first_update_step](state, hparams)

    return Runtime(
        init=jax.jit(jax.vmap(parts.trainer.init), in_shardings=sharding, out_shardings=sharding),
        run_chunk=run_chunk,
        policy=hopper_policy(parts.agent, parts.evaluate, config, sharding),
        reattach=lambda state: state,
        close=lambda: None,
        description=f"{config.num_envs} MJX envs per lane, "
        f"{config.updates_per_step} updates per vector step, {describe(sharding)}",
    )


def build(config: RunConfig) -> Components:
    env = HopperMJX(num_envs=config.num_envs, physics=config.physics)
    eval_env = HopperMJX(num_envs=config.eval_episodes, physics=config.physics)
    agent = build_policy_agent(config)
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
