"""The jitted training loop for host envs (Breakout): lanes inside, the host call outside vmap.

An ordered io_callback cannot be vmapped, so unlike `train.py` (which is vmapped from
outside), this loop carries a leading `[lanes]` axis itself: agents, replay and keys are
mapped per lane (`lane_map`: vmapped, or unrolled on CPU), and each vector step makes one
host call for all `lanes * envs` envs.

One *period* is `steps_per_period` vector steps (act, host step, replay write) followed
by `updates_per_period` gradient updates, so that there is one update per
`train_frequency` agent steps in every lane. A chunk is a `lax.scan` over
`periods_per_chunk` periods with `unroll` of them unrolled: on XLA CPU a convolution
inside a loop body runs ~10x slower (jax-ml/jax#12868; BENCHMARKS.md), and unrolling
takes it out of the loop.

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

from jaxrl_hb.agent import Agent, select_tree
from jaxrl_hb.buffers import BufferState
from jaxrl_hb.frame_replay import FrameItem, FrameReplay
from jaxrl_hb.train import ChunkMetrics, masked_mean, zero_unlearned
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


def lane_map(fn: Callable, num_lanes: int, unrolled: bool) -> Callable:
    """fn mapped over the leading lane axis of every argument and output.

    `unrolled=False`: `jax.vmap(fn)`. `unrolled=True`: fn traced once per lane on that
    lane's slices, outputs stacked. Why both: a vmapped convolution (batched kernels)
    lowers to a grouped convolution, which XLA CPU runs 1.6-1.9x slower than the same
    lanes as separate convolutions (benchmarks/cnn_update.py), while accelerators run
    the grouped one well and compile it faster. A single lane is never vmapped.
    """
    if num_lanes > 1 and not unrolled:
        return jax.vmap(fn)

    def per_lane(*args):
        outs = [fn(*jax.tree.map(lambda x, i=i: x[i], args)) for i in range(num_lanes)]
        return jax.tree.map(lambda *xs: jnp.stack(xs), *outs)

    return per_lane


def clip_reward(reward: chex.Array) -> chex.Array:
    """DQN's reward clipping to [-1, 1]: one scale of TD error across games."""
    return jnp.clip(reward, -1.0, 1.0)


def make_host_train(
    host_step: Callable,
    agent: Agent,
    buffer: FrameReplay,
    num_lanes: int,
    envs_per_lane: int,
    steps_per_period: int,
    updates_per_period: int,
    periods_per_chunk: int,
    unroll: int,
    memory_size_of: Callable[[PyTree], chex.Array],
    unroll_lanes: bool = False,
) -> HostTrainer:
    """host_step(actions int32 [lanes * envs]) -> HostStep of [lanes * envs] arrays.

    unroll_lanes: act and update each lane as its own computation (see `lane_map`).
    """
    lanes, envs = num_lanes, envs_per_lane

    def init(keys: chex.PRNGKey, hparams: PyTree, obs: chex.Array) -> HostTrainState:
        def one_lane(key, hp):
            key, agent_key = jax.random.split(key)
            return key, agent.init(agent_key, hp), buffer.init(memory_size_of(hp))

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
        """Act and step the host envs; the replay item is returned, written at chunk end."""
        keys = jax.vmap(jax.random.split)(state.key)  # [lanes, 2]
        actions = lane_map(agent.act, lanes, unroll_lanes)(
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
            obs=out.obs,
            first=out.first,
            key=keys[:, 0],
            env_steps=state.env_steps + envs,
        )
        return state, item, (out.game_over, out.game_score, out.game_length)

    def write_items(state: HostTrainState, items: FrameItem) -> HostTrainState:
        """Write a chunk's items (leaves [steps, lanes, envs, ...]) in order, in place.

        Why at the chunk's end, not per step: XLA CPU fuses a per-step ring write into
        the next sampler gather, which then reads the ring from before the write, so the
        write can no longer be in place and the whole ring (350 MB at 50k transitions) is
        copied on every step. Deferred, the gathers read only the chunk's input ring and
        the writes follow them (tied to the last agent state, so XLA knows the order).
        The price: a chunk samples transitions from before the chunk, not from within it.
        """
        # Always true, but computed from the newest params (so after every gather of the
        # chunk) in a way XLA cannot fold: it orders the writes after the reads.
        bits = jax.lax.bitcast_convert_type(
            jax.tree.leaves(state.agent)[0].reshape(-1)[0], jnp.int32
        )
        after_reads = (bits | 1) != 0
        items = jax.tree.map(lambda x: jnp.where(after_reads, x, jnp.zeros_like(x)), items)
        buffer_state = state.buffer
        for step in range(jax.tree.leaves(items)[0].shape[0]):
            buffer_state = buffer.add_lanes(buffer_state, jax.tree.map(lambda x: x[step], items))
        return state.replace(buffer=buffer_state)

    def learn(state: HostTrainState, hparams):
        def one_lane(agent_state, batch, key, hp, env_steps):
            new_agent, metrics = agent.update(agent_state, batch, hp, key)
            # A lane still before its own learning_starts (sweeps may differ) keeps still.
            started = env_steps >= hp.learning_starts
            return select_tree(started, new_agent, agent_state), metrics, started

        agent_state, key, metrics, started = state.agent, state.key, [], None
        for _ in range(updates_per_period):  # unrolled on purpose: no conv in a loop body
            keys = jax.vmap(lambda k: jax.random.split(k, 3))(key)  # [lanes, 3]
            key = keys[:, 0]
            # Sampled across lanes in one gather (see FrameReplay.sample_lanes), not vmapped.
            # gamma is read by an n-step replay only (it sums the rewards).
            batch = buffer.sample_lanes(state.buffer, keys[:, 1], hparams.gamma)
            agent_state, m, started = lane_map(one_lane, lanes, unroll_lanes)(
                agent_state, batch, keys[:, 2], hparams, state.env_steps
            )
            metrics.append(m)
        metrics = jax.tree.map(lambda *m: jnp.mean(jnp.stack(m), axis=0), *metrics)
        return state.replace(agent=agent_state, key=key), metrics, started

    def period(state: HostTrainState, hparams, do_learn: bool):
        items, outs = [], []
        for _ in range(steps_per_period):
            state, item, out = vector_step(state, hparams)
            items.append(item)
            outs.append(out)
        stack = lambda *x: jnp.stack(x)  # noqa: E731
        items = jax.tree.map(stack, *items)  # [steps, lanes, envs, ...]
        games = jax.tree.map(stack, *outs)  # [steps, lanes, envs]
        if do_learn:
            state, metrics, started = learn(state, hparams)
        else:
            # NaN metrics named and shaped as the updates' own (traced abstractly, not run).
            _, shapes, _ = jax.eval_shape(learn, state, hparams)
            metrics = jax.tree.map(lambda s: jnp.full(s.shape, jnp.nan, s.dtype), shapes)
            started = jnp.zeros((lanes,), bool)
        return state, (items, games, metrics, started)

    def run_chunk(state: HostTrainState, hparams, learn: bool):
        state, (items, games, metrics, started) = jax.lax.scan(
            lambda s, _: period(s, hparams, learn),
            state,
            None,
            length=periods_per_chunk,
            unroll=unroll,
        )
        state = write_items(state, jax.tree.map(lambda x: x.reshape((-1,) + x.shape[2:]), items))
        over, score, length = games  # [periods, steps, lanes, envs]

        def per_lane(x):  # [periods, steps, lanes, envs] -> [lanes, periods * steps * envs]
            return jnp.moveaxis(x, 2, 0).reshape(lanes, -1)

        over_f = per_lane(over).astype(jnp.float32)
        learned = jnp.moveaxis(started, 1, 0).astype(jnp.float32)  # [lanes, periods]
        agent_metrics = {
            k: jax.vmap(masked_mean)(zero_unlearned(jnp.moveaxis(v, 1, 0), learned), learned)
            for k, v in metrics.items()
        }
        if agent.exploration is not None:
            agent_metrics["epsilon"] = jax.vmap(agent.exploration)(hparams, state.env_steps)
        chunk = ChunkMetrics(
            env_steps=state.env_steps,
            episodes=jnp.sum(per_lane(over).astype(jnp.int32), axis=1),
            episode_return=jax.vmap(masked_mean)(per_lane(score), over_f),
            episode_length=jax.vmap(masked_mean)(per_lane(length).astype(jnp.float32), over_f),
            updates=jnp.sum(learned, axis=1).astype(jnp.int32) * updates_per_period,
            agent=agent_metrics,
        )
        return state, chunk

    return HostTrainer(init=init, run_chunk=run_chunk)
