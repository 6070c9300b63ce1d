"""The one training loop, for JAX envs (MJX) and host envs (ALE) alike: lanes inside.

`make_loop(env_side, agent, replay, spec)` returns a `Loop` of pure functions:
  init(keys [lanes], hparams [lanes], carry=None) -> LoopState
  run_chunk(state, hparams [lanes], learn: bool static) -> (state, ChunkMetrics [lanes])
Every leaf of the state carries a leading `[lanes]` axis (a seed or hyperparameter sweep
in one program). The loop knows nothing of the algorithm: the env side (`EnvSide`)
steps every lane's envs and makes the replay items, the replay (`LaneReplay`) stores
and samples them, and the agent (`agent.Agent`) acts and updates.

One *period* is `steps_per_period` vector steps (act in every lane, step the envs, make
the replay items) followed by `updates_per_period` gradient updates per lane. A chunk
is a `lax.scan` over `periods_per_chunk` periods; Python regains control between chunks
for logging and checkpoints, and chunk shapes never change, so each `learn` value
compiles once. With `learn=False` a chunk compiles without updates at all: it is the
warm-up before every lane's `learning_starts`, where a vmapped `cond` would compute the
updates and throw them away. A lane still before its own `learning_starts` inside a
learning chunk keeps its agent unchanged (sweeps may differ in it).

`LoopSpec` holds what differs between a cheap-env MLP learner and a CNN learner fed by a
host env, each a choice measured on CPU (BENCHMARKS.md):
- `unroll`, `unroll_updates`: a convolution inside an XLA CPU loop body runs ~10x slower
  (jax-ml/jax#12868), so CNN learners unroll their periods and updates; MLP learners scan.
- `unroll_lanes`: a vmapped convolution becomes a grouped one, slow on XLA CPU, so CNN
  lanes can be traced one by one (`lane_map`).
- `defer_writes`: write a chunk's replay items at its end (`write_deferred`).
Each lane's key is split the same way whatever the spec (`period_keys`).
"""

from collections.abc import Callable
from typing import NamedTuple

import chex
import jax
import jax.numpy as jnp
from flax import struct

from jaxrl_hb.core.agent import Agent, select_tree
from jaxrl_hb.core.trees import PyTree
from jaxrl_hb.envs.base import Env
from jaxrl_hb.envs.sides import EnvSide, EpisodeEnds, jax_env_side
from jaxrl_hb.replay.uniform import BufferState, LaneReplay, ReplayBuffer, laned_uniform


@struct.dataclass
class LoopState:
    """Every leaf has a leading [lanes] axis. The field names are those of the
    checkpoints, so they stay as they are."""

    agent: PyTree
    env: PyTree  # the env side's carry: an EnvState (JAX envs), a HostCarry (host envs)
    buffer: BufferState
    key: chex.PRNGKey  # [lanes]
    env_steps: chex.Array  # int32 [lanes]: env steps taken per lane (all its envs)


@struct.dataclass
class ChunkMetrics:
    """Per-chunk summaries, each `[lanes]`."""

    env_steps: chex.Array  # env steps at the end of the chunk
    episodes: chex.Array  # episodes finished within the chunk
    episode_return: chex.Array  # mean return of those episodes (NaN if none finished)
    episode_length: chex.Array  # mean length of those episodes (NaN if none finished)
    updates: chex.Array  # gradient updates done within the chunk
    agent: dict  # mean of each agent metric over the chunk's updates (NaN if none)


class LoopSpec(NamedTuple):
    """The loop's static shape (see the module docstring for the CPU choices)."""

    num_lanes: int
    steps_per_period: int
    updates_per_period: int
    periods_per_chunk: int
    unroll: int = 1
    unroll_updates: bool = False
    unroll_lanes: bool = False
    defer_writes: bool = False


class Loop(NamedTuple):
    init: Callable  # (keys [lanes], hparams [lanes], carry=None) -> LoopState
    run_chunk: Callable  # (state, hparams [lanes], learn: bool static) -> (state, ChunkMetrics)


def lane_map(fn: Callable, num_lanes: int, unrolled: bool) -> Callable:
    """fn mapped over the leading lane axis of every argument and output.

    `unrolled=False`: `jax.vmap(fn)`. `unrolled=True`: fn traced once per lane on that
    lane's slices, outputs stacked. Why both: a vmapped convolution (batched kernels)
    lowers to a grouped convolution, which XLA CPU runs 1.6-1.9x slower than the same
    lanes as separate convolutions (benchmarks/cnn_update.py), while accelerators run
    the grouped one well and compile it faster.
    """
    if not unrolled:
        return jax.vmap(fn)

    def per_lane(*args):
        outs = [fn(*jax.tree.map(lambda x, i=i: x[i], args)) for i in range(num_lanes)]
        return jax.tree.map(lambda *xs: jnp.stack(xs), *outs)

    return per_lane


def zero_unlearned(values: chex.Array, learned: chex.Array) -> chex.Array:
    """Zero the metrics of periods without updates; a NaN from a real update stays."""
    return jnp.where(learned > 0, values, 0.0)


def masked_mean(values: chex.Array, weights: chex.Array) -> chex.Array:
    total = jnp.sum(weights)
    return jnp.where(total > 0, jnp.sum(values * weights) / jnp.maximum(total, 1), jnp.nan)


def nan_like(shapes: PyTree) -> PyTree:
    """NaN arrays of the given ShapeDtypeStructs: the metrics of updates not run."""
    return jax.tree.map(lambda s: jnp.full(s.shape, jnp.nan, s.dtype), shapes)


def period_keys(key: chex.PRNGKey, spec: LoopSpec):
    """One lane's keys for a period: (next key, act keys [steps], update keys [updates, 2]
    (sample, agent)).

    Every vector step splits its key three ways (next, act, learn) and the period's
    updates split the last step's learn key, one (sample, agent) pair each; the chain
    moves on by the same splits whether or not the period learns.
    """
    act_keys = []
    for _ in range(spec.steps_per_period):
        key, act_key, learn_key = jax.random.split(key, 3)
        act_keys.append(act_key)
    update_keys = jax.vmap(jax.random.split)(jax.random.split(learn_key, spec.updates_per_period))
    return key, jnp.stack(act_keys), update_keys


def write_deferred(replay: LaneReplay, state: LoopState, items: PyTree) -> LoopState:
    """Write a chunk's items (leaves [steps, lanes, envs, ...]) in order, in place.

    Why at the chunk's end, not per step: XLA CPU fuses a per-step ring write into the
    next sampler gather, which then reads the ring from before the write, so the write
    can no longer be in place and the whole ring (350 MB for 50k Atari transitions) is
    copied on every step. Deferred, the gathers read only the chunk's input ring and the
    writes follow them (tied to the last agent state, so XLA knows the order). The
    price: a chunk samples transitions from before the chunk, not from within it.
    """
    # Always true, but computed from the newest params (so after every gather of the
    # chunk) in a way XLA cannot fold: it orders the writes after the reads.
    bits = jax.lax.bitcast_convert_type(jax.tree.leaves(state.agent)[0].reshape(-1)[0], jnp.int32)
    after_reads = (bits | 1) != 0
    items = jax.tree.map(lambda x: jnp.where(after_reads, x, jnp.zeros_like(x)), items)
    buffer_state = state.buffer
    for step in range(jax.tree.leaves(items)[0].shape[0]):
        buffer_state = replay.add_lanes(buffer_state, jax.tree.map(lambda x: x[step], items))
    return state.replace(buffer=buffer_state)


def reduce_chunk(
    state: LoopState, ends: EpisodeEnds, started: chex.Array, metrics: dict, spec: LoopSpec
) -> ChunkMetrics:
    """The chunk's summaries per lane, from the periods' outputs.

    ends: leaves [periods, steps, lanes, envs]; started: bool [periods, lanes];
    metrics: each [periods, lanes], the period's mean over its updates.
    """

    def per_lane(x):  # [periods, steps, lanes, envs] -> [lanes, periods * steps, envs]
        x = jnp.moveaxis(x, 2, 0)
        return x.reshape((x.shape[0], -1, x.shape[-1]))

    done = per_lane(ends.done)
    done_f = done.astype(jnp.float32)
    learned = jnp.moveaxis(started, 1, 0).astype(jnp.float32)  # [lanes, periods]
    return ChunkMetrics(
        env_steps=state.env_steps,
        episodes=jnp.sum(done.astype(jnp.int32), axis=(1, 2)),
        episode_return=jax.vmap(masked_mean)(per_lane(ends.score), done_f),
        episode_length=jax.vmap(masked_mean)(per_lane(ends.length).astype(jnp.float32), done_f),
        updates=jnp.sum(learned, axis=1).astype(jnp.int32) * spec.updates_per_period,
        agent={
            k: jax.vmap(masked_mean)(zero_unlearned(jnp.moveaxis(v, 1, 0), learned), learned)
            for k, v in metrics.items()
        },
    )


def make_loop(
    env_side: EnvSide,
    agent: Agent,
    replay: LaneReplay,
    spec: LoopSpec,
    memory_size_of: Callable[[PyTree], chex.Array | None] = lambda hparams: None,
) -> Loop:
    """Compose the env side, agent and replay into a laned `init` and `run_chunk`.

    memory_size_of(hparams) gives a lane's live replay capacity (None: the allocation).
    """
    period = make_period(env_side, agent, replay, spec)

    def init(keys: chex.PRNGKey, hparams: PyTree, carry: PyTree = None) -> LoopState:
        def one_lane(key, hp):
            if env_side.reset is None:
                key, agent_key = jax.random.split(key)
                env_key = None
            else:
                key, agent_key, env_key = jax.random.split(key, 3)
            return key, agent.init(agent_key, hp), replay.init(memory_size_of(hp)), env_key

        keys, agent_state, buffer_state, env_keys = jax.vmap(one_lane)(keys, hparams)
        if env_side.reset is not None:
            carry = env_side.reset(env_keys)
        steps = jnp.zeros((spec.num_lanes,), jnp.int32)
        return LoopState(
            agent=agent_state, env=carry, buffer=buffer_state, key=keys, env_steps=steps
        )

    def run_chunk(state: LoopState, hparams: PyTree, learn: bool = True):
        state, (items, ends, metrics, started) = jax.lax.scan(
            lambda s, _: period(s, hparams, learn),
            state,
            None,
            length=spec.periods_per_chunk,
            unroll=spec.unroll,
        )
        if spec.defer_writes:  # [periods, steps, lanes, ...] -> [periods * steps, lanes, ...]
            flat = jax.tree.map(lambda x: x.reshape((-1,) + x.shape[2:]), items)
            state = write_deferred(replay, state, flat)
        chunk = reduce_chunk(state, ends, started, metrics, spec)
        if agent.exploration is not None:
            chunk.agent["epsilon"] = jax.vmap(agent.exploration)(hparams, state.env_steps)
        return state, chunk

    return Loop(init=init, run_chunk=run_chunk)


def make_period(env_side: EnvSide, agent: Agent, replay: LaneReplay, spec: LoopSpec):
    """period(state, hparams, do_learn: static) -> (state, (items, ends, metrics, started)):
    the period's vector steps in every lane, then (if do_learn) its updates.

    items: the replay items still to write (leaves [steps, lanes, envs, ...]; None when
    written as they come); ends: EpisodeEnds [steps, lanes, envs]; metrics: each [lanes];
    started: bool [lanes], the lanes past their learning_starts that learned.
    """
    lanes = spec.num_lanes
    update_rule = make_update_rule(agent, replay, spec)
    act = lane_map(agent.act, lanes, spec.unroll_lanes)

    def period(state: LoopState, hparams, do_learn: bool):
        next_key, act_keys, update_keys = jax.vmap(lambda k: period_keys(k, spec))(state.key)
        state = state.replace(key=next_key)
        items, ends = [], []
        for step in range(spec.steps_per_period):
            obs = env_side.obs(state.env)
            actions = act(state.agent, obs, act_keys[:, step], hparams, state.env_steps)
            carry, item, end = env_side.step(state.env, actions)
            state = state.replace(env=carry, env_steps=state.env_steps + obs.shape[1])
            if spec.defer_writes:
                items.append(item)
            else:
                state = state.replace(buffer=replay.add_lanes(state.buffer, item))
            ends.append(end)
        stack = lambda *x: jnp.stack(x)  # noqa: E731
        ends = jax.tree.map(stack, *ends)  # [steps, lanes, envs]
        items = jax.tree.map(stack, *items) if items else None
        args = (state.agent, state.buffer, update_keys, hparams)
        if do_learn:
            new_agent, metrics = update_rule(*args)
            started = state.env_steps >= hparams.learning_starts  # [lanes]
            state = state.replace(agent=jax.vmap(select_tree)(started, new_agent, state.agent))
        else:  # NaN metrics named and shaped as the updates' own (traced, not run)
            metrics = nan_like(jax.eval_shape(update_rule, *args)[1])
            started = jnp.zeros((lanes,), bool)
        return state, (items, ends, metrics, started)

    return period


def make_update_rule(agent: Agent, replay: LaneReplay, spec: LoopSpec) -> Callable:
    """update(agent [lanes], buffer [lanes], keys [lanes, updates, 2], hparams [lanes])
    -> (agent, metrics each [lanes]): a period's updates in every lane, metrics averaged.

    Scanned (`unroll_updates=False`): each lane scans its updates, in blocks of the
    agent's `block_size` when they tile the period, so a block computes only what it keeps
    (TD3: the actor's step once per policy_delay). Unrolled: each update samples every
    lane in one gather (`replay.sample_lanes`) and has no loop around its convolutions.
    """
    updates = spec.updates_per_period
    on_lanes = lambda fn: lane_map(fn, spec.num_lanes, spec.unroll_lanes)  # noqa: E731

    def sampled_with(agent_state, hparams):  # one lane's, or every lane's through on_lanes
        if agent.replay_view is None:
            return hparams
        return agent.replay_view(agent_state, hparams)

    def unrolled(agent_state, buffer_state, keys, hparams):
        metrics = []
        view_lanes = sampled_with if agent.replay_view is None else on_lanes(sampled_with)
        for u in range(updates):
            view = view_lanes(agent_state, hparams)
            batch = replay.sample_lanes(buffer_state, keys[:, u, 0], view)
            agent_state, m = on_lanes(agent.update)(agent_state, batch, hparams, keys[:, u, 1])
            metrics.append(m)
        return agent_state, jax.tree.map(lambda *m: jnp.mean(jnp.stack(m), axis=0), *metrics)

    block = agent.block_size if agent.update_block is not None else 1
    if updates % block:
        block = 1

    def scanned_lane(agent_state, buffer_state, keys, hp):
        def one_update(agent_state, pair):
            batch = replay.sample(buffer_state, pair[0], sampled_with(agent_state, hp))
            return agent.update(agent_state, batch, hp, pair[1])

        def one_block(agent_state, pairs):
            view = sampled_with(agent_state, hp)  # a block is short: one view for all
            batches = jax.vmap(lambda k: replay.sample(buffer_state, k, view))(pairs[:, 0])
            return agent.update_block(agent_state, batches, hp, pairs[:, 1])

        if block == 1:
            agent_state, metrics = jax.lax.scan(one_update, agent_state, keys)
        else:
            blocks = keys.reshape((updates // block, block) + keys.shape[1:])
            agent_state, metrics = jax.lax.scan(one_block, agent_state, blocks)
        return agent_state, jax.tree.map(jnp.mean, metrics)

    return unrolled if spec.unroll_updates else on_lanes(scanned_lane)


def make_jax_env_loop(
    env: Env,
    agent: Agent,
    buffer: ReplayBuffer,
    periods_per_chunk: int,
    updates_per_step: int,
    num_lanes: int = 1,
    memory_size_of: Callable[[PyTree], chex.Array | None] = lambda hparams: None,
) -> Loop:
    """The loop over a JAX env with a uniform replay, for MLP learners: one vector step per
    period, so every step may learn (`updates_per_step` updates), periods scanned."""
    spec = LoopSpec(
        num_lanes=num_lanes,
        steps_per_period=1,
        updates_per_period=updates_per_step,
        periods_per_chunk=periods_per_chunk,
    )
    return make_loop(jax_env_side(env), agent, laned_uniform(buffer), spec, memory_size_of)
