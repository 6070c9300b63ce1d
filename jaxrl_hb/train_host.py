"""The jitted training loop for host envs (Breakout): lanes inside, the host call outside vmap.

An ordered io_callback cannot be vmapped, so unlike `train.py` (which is vmapped from
outside), this loop carries a leading `[lanes]` axis itself: agents, replay and keys are
vmapped per lane, and each vector step makes one host call for all `lanes * envs` envs.

One *period* is `steps_per_period` vector steps (act, host step, replay write) followed
by `updates_per_period` gradient updates, so that there is one update per
`train_frequency` agent steps in every lane. A chunk is a `lax.scan` over
`periods_per_chunk` periods with `unroll` of them unrolled: on XLA CPU a convolution
inside a loop body runs ~10x slower (FACTS.md), and unrolling takes it out of the loop.

`run_chunk(state, hparams, learn)` compiles twice at most: `learn=False` collects only
(before every lane's `learning_starts`), so the warm-up does not pay for updates that a
vmapped `cond` would compute and throw away.
"""

from collections.abc import Callable
from typing import NamedTuple

import chex
import jax
import jax.numpy as jnp
from flax import struct

from jaxrl_hb.agents import Agent
from jaxrl_hb.agents.ddpg import _select
from jaxrl_hb.buffers import BufferState, ReplayBuffer
from jaxrl_hb.frame_replay import FrameItem
from jaxrl_hb.train import ChunkMetrics, _masked_mean
from jaxrl_hb.types import PyTree


@struct.dataclass
class HostTrainState:
    """Every leaf has a leading [lanes] axis."""

    agent: PyTree
    buffer: BufferState
    obs: chex.Array  # uint8 [lanes, envs, 4, 84, 84]: the stacks acted on next
    first: chex.Array  # bool [lanes, envs]: obs starts a new game
    key: chex.PRNGKey  # [lanes]
    env_steps: chex.Array  # int32 [lanes]: agent steps taken per lane (all its envs)


class HostTrainer(NamedTuple):
    init: Callable  # (keys [lanes], hparams [lanes], obs [lanes, envs, ...]) -> state
    run_chunk: Callable  # (state, hparams, learn: bool static) -> (state, ChunkMetrics)


def clip_reward(reward: chex.Array) -> chex.Array:
    """DQN's reward clipping to [-1, 1]: one scale of TD error across games."""
    return jnp.clip(reward, -1.0, 1.0)


def make_host_train(
    host_step: Callable,
    agent: Agent,
    buffer: ReplayBuffer,
    num_lanes: int,
    envs_per_lane: int,
    steps_per_period: int,
    updates_per_period: int,
    periods_per_chunk: int,
    unroll: int,
    capacity_of: Callable[[PyTree], chex.Array],
) -> HostTrainer:
    """host_step(actions int32 [lanes * envs]) -> HostStep of [lanes * envs] arrays."""
    lanes, envs = num_lanes, envs_per_lane

    def init(keys: chex.PRNGKey, hparams: PyTree, obs: chex.Array) -> HostTrainState:
        def one_lane(key, hp):
            key, agent_key = jax.random.split(key)
            return key, agent.init(agent_key, hp), buffer.init(capacity_of(hp))

        keys, agent_state, buffer_state = jax.vmap(one_lane)(keys, hparams)
        return HostTrainState(
            agent=agent_state,
            buffer=buffer_state,
            obs=obs,
            first=jnp.ones((lanes, envs), bool),
            key=keys,
            env_steps=jnp.zeros((lanes,), jnp.int32),
        )

    def split_lanes(x):
        return x.reshape((lanes, envs) + x.shape[1:])

    def vector_step(state: HostTrainState, hparams):
        keys = jax.vmap(jax.random.split)(state.key)  # [lanes, 2]
        actions = jax.vmap(agent.act)(
            state.agent, state.obs, keys[:, 1], hparams, state.env_steps
        )  # [lanes, envs]
        out = jax.tree.map(split_lanes, host_step(actions.reshape(-1)))
        item = FrameItem(
            frame=state.obs[:, :, -1],
            action=actions,
            reward=clip_reward(out.reward),
            terminated=out.terminated,
            first=state.first,
        )
        state = state.replace(
            buffer=jax.vmap(buffer.add)(state.buffer, item),
            obs=out.obs,
            first=out.first,
            key=keys[:, 0],
            env_steps=state.env_steps + envs,
        )
        return state, (out.game_over, out.game_score, out.game_length)

    def learn(state: HostTrainState, hparams):
        def one_lane(agent_state, buffer_state, key, hp, env_steps):
            key, sample_key, update_key = jax.random.split(key, 3)
            batch = buffer.sample(buffer_state, sample_key)
            new_agent, metrics = agent.update(agent_state, batch, hp, update_key)
            # A lane still before its own learning_starts (sweeps may differ) keeps still.
            started = env_steps >= hp.learning_starts
            return _select(started, new_agent, agent_state), key, metrics, started

        agent_state, key, metrics, started = state.agent, state.key, [], None
        for _ in range(updates_per_period):  # unrolled on purpose: no conv in a loop body
            agent_state, key, m, started = jax.vmap(one_lane)(
                agent_state, state.buffer, key, hparams, state.env_steps
            )
            metrics.append(m)
        metrics = jax.tree.map(lambda *m: jnp.mean(jnp.stack(m), axis=0), *metrics)
        return state.replace(agent=agent_state, key=key), metrics, started

    def period(state: HostTrainState, hparams, do_learn: bool):
        outs = []
        for _ in range(steps_per_period):
            state, out = vector_step(state, hparams)
            outs.append(out)
        games = jax.tree.map(lambda *x: jnp.stack(x), *outs)  # [steps, lanes, envs]
        if do_learn:
            state, metrics, started = learn(state, hparams)
        else:
            nan = jnp.full((lanes,), jnp.nan, jnp.float32)
            metrics = {name: nan for name in agent.metric_names}
            started = jnp.zeros((lanes,), bool)
        return state, (games, metrics, started)

    def run_chunk(state: HostTrainState, hparams, learn: bool):
        state, (games, metrics, started) = jax.lax.scan(
            lambda s, _: period(s, hparams, learn),
            state,
            None,
            length=periods_per_chunk,
            unroll=unroll,
        )
        over, score, length = games  # [periods, steps, lanes, envs]

        def per_lane(x):  # [periods, steps, lanes, envs] -> [lanes, periods * steps * envs]
            return jnp.moveaxis(x, 2, 0).reshape(lanes, -1)

        over_f = per_lane(over).astype(jnp.float32)
        learned = jnp.moveaxis(started, 1, 0).astype(jnp.float32)  # [lanes, periods]
        agent_metrics = {
            k: jax.vmap(_masked_mean)(jnp.moveaxis(jnp.nan_to_num(v), 1, 0), learned)
            for k, v in metrics.items()
        }
        if agent.exploration is not None:
            agent_metrics["epsilon"] = jax.vmap(agent.exploration)(hparams, state.env_steps)
        chunk = ChunkMetrics(
            env_steps=state.env_steps,
            episodes=jnp.sum(per_lane(over).astype(jnp.int32), axis=1),
            episode_return=jax.vmap(_masked_mean)(per_lane(score), over_f),
            episode_length=jax.vmap(_masked_mean)(per_lane(length).astype(jnp.float32), over_f),
            updates=jnp.sum(learned, axis=1).astype(jnp.int32) * updates_per_period,
            agent=agent_metrics,
        )
        return state, chunk

    return HostTrainer(init=init, run_chunk=run_chunk)
