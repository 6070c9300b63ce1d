"""Replay for Atari that stores every frame once, as uint8, and rebuilds stacks on sampling.

Storing each transition's 4-frame obs and next obs takes 8 frames per step (56 GB for 1M
steps); this buffer keeps one 84x84 frame per env step (7 GB for 1M) plus the action,
reward, `terminated` and `first` flags of that step, in a ring over time:

    slot t, env e:  frame = newest frame of obs_t,  a_t, r_t, terminated_t, first_t

A transition at slot t is (stack(t), a_t, r_t, stack(t + 1), terminated_t) where
stack(t) = frames t-3..t, with every frame from before the most recent `first` in that
window set to zero (ALE pads a new game's stack with zeros, so replayed stacks equal the
ones the agent acted on). Slot t is not a transition when step t was ALE's auto-reset
(`first_{t+1}`): the sampler then takes a neighbour, which always is one.

With `n_step` n > 1 a sampled transition sums up to n rewards (Mnih et al.'s multi-step
target as Rainbow and DrQ use it): from slot t it takes rewards r_t .. r_{t+m-1} and
bootstraps from stack(t + m), where m <= n stops early at a `terminated` step (a life
loss or game over: no bootstrap) or before an auto-reset slot (a truncated game:
bootstrap from its final stack), so a return never crosses into another game. gamma is
then given to the sampler, which returns the discounted sum as `reward` and
gamma^m (1 - terminated) as `discount`. A traced `horizon` h <= n may cap m at h too, so
one buffer serves a horizon that changes during training (BBF's n-step annealing).

`make_frame_buffer` returns a `ReplayBuffer(init, add, sample)` like `buffers.py`'s, with
the live capacity a state leaf so sweep lanes can wrap at their own memory size.
"""

import functools
from typing import NamedTuple

import chex
import jax
import jax.numpy as jnp
from flax import struct

from jaxrl_hb.core.trees import Transition, tree_nbytes
from jaxrl_hb.envs.atari import FRAME_SHAPE, STACK
from jaxrl_hb.replay.uniform import BufferState, LaneReplay

# Slots t-3 .. t+1: the frames behind one (1-step) transition's obs and next obs.
WINDOW = STACK + 1


def window(n_step: int = 1) -> int:
    """Slots t-3 .. t+n behind an n-step transition from slot t."""
    return STACK + n_step


def reserved_slots(n_step: int = 1) -> int:
    """Unsampleable slots: the 3 oldest (their stack reaches past the ring) and the n
    newest (the frames their return reaches are not written yet)."""
    return STACK - 1 + n_step


@struct.dataclass
class FrameItem:
    """What one vector env step writes: leading axis [envs]."""

    frame: chex.Array  # uint8 [envs, 84, 84]: newest frame of the obs acted on
    action: chex.Array  # int [envs]
    reward: chex.Array  # float32 [envs] (already clipped for learning)
    terminated: chex.Array  # bool [envs]
    first: chex.Array  # bool [envs]: the obs acted on is a new game's first


def frame_item_example(num_envs: int) -> FrameItem:
    return FrameItem(
        frame=jnp.zeros((num_envs,) + FRAME_SHAPE, jnp.uint8),
        action=jnp.zeros((num_envs,), jnp.uint8),
        reward=jnp.zeros((num_envs,), jnp.float32),
        terminated=jnp.zeros((num_envs,), bool),
        first=jnp.zeros((num_envs,), bool),
    )


def frame_buffer_nbytes(memory_size: int, num_envs: int) -> int:
    """Bytes allocated for `memory_size` transitions written `num_envs` at a time."""
    slots = memory_size // num_envs
    # From shapes only: the memory check runs it before anything is built or compiled.
    return slots * tree_nbytes(jax.eval_shape(lambda: frame_item_example(num_envs)))


class SlotIndex(NamedTuple):
    time: chex.Array  # int32 [batch]: ring slot t of the transition
    env: chex.Array  # int32 [batch]


def _keep_mask(firsts: chex.Array) -> chex.Array:
    """firsts bool [..., STACK] of a stack's slots -> keep bool [..., STACK].

    Frame j survives when no later slot of the stack starts a new game.
    """
    later = jnp.cumsum(firsts[..., ::-1].astype(jnp.int32), axis=-1)[..., ::-1]  # sum j..end
    later_after = jnp.concatenate([later[..., 1:], jnp.zeros_like(later[..., :1])], axis=-1)
    return later_after == 0


class FrameLayout(NamedTuple):
    """The static shape of a frame ring, which every buffer function reads."""

    max_slots: int  # time slots allocated (memory_size // num_envs)
    batch_size: int
    num_envs: int
    n_step: int


def _init(layout: FrameLayout, capacity=None) -> BufferState:
    example = frame_item_example(layout.num_envs)
    data = jax.tree.map(lambda x: jnp.zeros((layout.max_slots,) + x.shape, x.dtype), example)
    slots = layout.max_slots if capacity is None else jnp.asarray(capacity) // layout.num_envs
    return BufferState(
        data=data,
        position=jnp.zeros((), jnp.int32),
        size=jnp.zeros((), jnp.int32),
        capacity=jnp.asarray(slots, jnp.int32),
    )


def _add(state: BufferState, item: FrameItem) -> BufferState:
    one = jax.tree.map(lambda x: x[None], (state, item))
    return jax.tree.map(lambda x: x[0], _add_lanes(*one))


def _add_lanes(state: BufferState, item: FrameItem) -> BufferState:
    """`add` for lane-stacked states (leaves [lanes, ...]), in place.

    A vmapped `add` (or a scatter) becomes a select over the written slot that XLA CPU
    cannot run in place, so it copies the whole ring (350 MB at 50k transitions) on
    every step; one plain dynamic-update-slice per lane is written in place.
    """
    item = item.replace(action=item.action.astype(jnp.uint8))

    def write(buf, x):
        for lane in range(buf.shape[0]):  # lanes are few and static
            start = (lane, state.position[lane]) + (0,) * (buf.ndim - 2)
            buf = jax.lax.dynamic_update_slice(buf, x[lane][None, None], start)
        return buf

    return state.replace(
        data=jax.tree.map(write, state.data, item),
        position=(state.position + 1) % state.capacity,
        size=jnp.minimum(state.size + 1, state.capacity),
    )


def _slot_of_age(layout: FrameLayout, state: BufferState, age: chex.Array) -> chex.Array:
    """Slot of the transition `age` steps before the newest complete one (whose n
    steps of frames are all written)."""
    return (state.position - 1 - layout.n_step - age) % state.capacity


def _num_sampleable(layout: FrameLayout, state: BufferState) -> chex.Array:
    return jnp.maximum(state.size - reserved_slots(layout.n_step), 1)


def _is_transition(state: BufferState, index: SlotIndex) -> chex.Array:
    """bool [batch]: slot t holds a transition (step t was not ALE's auto-reset)."""
    next_slot = (index.time + 1) % state.capacity
    return ~state.data.first[next_slot, index.env]


def _transition_at_lanes(
    layout: FrameLayout, state: BufferState, index: SlotIndex, gamma=None, horizon=None
) -> Transition:
    """Transitions of lane-stacked states (leaves [lanes, ...]; index [lanes, batch];
    gamma [lanes] and horizon int [lanes] (None: n_step), read only when n_step > 1).

    The lane is an explicit gather index, not a vmap axis: XLA CPU runs a gather
    whose operand is vmapped as a slow element-by-element loop (~100 ms per batch).
    """
    if layout.n_step > 1:
        return _n_step_transition_at_lanes(layout, state, index, gamma, horizon)
    num_lanes = index.time.shape[0]
    offsets = jnp.arange(-(STACK - 1), 2)  # t-3 .. t+1
    capacity = state.capacity[:, None, None]
    slots = (index.time[..., None] + offsets) % capacity  # [lanes, batch, WINDOW]
    lane = jnp.arange(num_lanes)[:, None, None]
    env = index.env[..., None]
    frames = state.data.frame[lane, slots, env]  # [lanes, batch, WINDOW, 84, 84]
    firsts = state.data.first[lane, slots, env]  # [lanes, batch, WINDOW]

    def stack(lo):
        keep = _keep_mask(firsts[..., lo : lo + STACK])
        return jnp.where(keep[..., None, None], frames[:, :, lo : lo + STACK], 0)

    lane, t, e = lane[..., 0], index.time, index.env
    return Transition(
        obs=stack(0),
        action=state.data.action[lane, t, e].astype(jnp.int32),
        reward=state.data.reward[lane, t, e],
        next_obs=stack(1),
        terminated=state.data.terminated[lane, t, e],
    )


def _stacks_at(state: BufferState, lane, slot, env) -> chex.Array:
    """uint8 [lanes, batch, 4, 84, 84]: stack(slot) for index arrays [lanes, batch]."""
    slots = (slot[..., None] + jnp.arange(-(STACK - 1), 1)) % state.capacity[:, None, None]
    lane, env = lane[..., None], env[..., None]
    keep = _keep_mask(state.data.first[lane, slots, env])
    return jnp.where(keep[..., None, None], state.data.frame[lane, slots, env], 0)


def _n_step_transition_at_lanes(
    layout: FrameLayout, state: BufferState, index: SlotIndex, gamma, horizon=None
) -> Transition:
    """`transition_at_lanes` for n_step > 1: m <= min(n, horizon) rewards, then
    stack(t + m)."""
    if gamma is None:
        raise ValueError(f"an n-step replay (n_step={layout.n_step}) samples with gamma")
    n_step, num_lanes = layout.n_step, index.time.shape[0]
    capacity = state.capacity[:, None, None]
    lane = jnp.arange(num_lanes)[:, None]
    lane3, env3 = lane[..., None], index.env[..., None]
    steps = (index.time[..., None] + jnp.arange(n_step)) % capacity  # t .. t+n-1
    rewards = state.data.reward[lane3, steps, env3]  # [lanes, batch, n]
    terminated = state.data.terminated[lane3, steps, env3]
    # Slot t+k+1 is a transition unless the slot after it starts a game (auto-reset).
    after_next = (index.time[..., None] + jnp.arange(2, n_step + 1)) % capacity
    next_is_reset = state.data.first[lane3, after_next, env3]  # [lanes, batch, n-1]
    goes_on = ~terminated[..., :-1] & ~next_is_reset
    ones = jnp.ones_like(goes_on[..., :1])
    counted = jnp.cumprod(jnp.concatenate([ones, goes_on], axis=-1), axis=-1)  # [.., n]
    if horizon is not None:  # the window stays n slots; rewards past the horizon drop out
        within = jnp.arange(n_step) < jnp.asarray(horizon, jnp.int32)[:, None, None]
        counted = counted * within
    m = jnp.sum(counted, axis=-1)  # 1 .. n rewards
    g = jnp.asarray(gamma, jnp.float32)[:, None, None]
    powers = g ** jnp.arange(n_step, dtype=jnp.float32)  # [lanes, 1, n]
    last_terminated = jnp.take_along_axis(terminated, (m - 1)[..., None], axis=-1)[..., 0]
    bootstrap = g[..., 0] ** m.astype(jnp.float32)
    return Transition(
        obs=_stacks_at(state, lane, index.time, index.env),
        action=state.data.action[lane, index.time, index.env].astype(jnp.int32),
        reward=jnp.sum(jnp.where(counted, powers * rewards, 0.0), axis=-1),
        next_obs=_stacks_at(state, lane, (index.time + m) % capacity[..., 0], index.env),
        terminated=last_terminated,
        discount=jnp.where(last_terminated, 0.0, bootstrap),
    )


def _transition_at(
    layout: FrameLayout, state: BufferState, index: SlotIndex, gamma=None, horizon=None
) -> Transition:
    one = jax.tree.map(lambda x: x[None], (state, index))
    gamma, horizon = (None if x is None else jnp.asarray(x)[None] for x in (gamma, horizon))
    return jax.tree.map(lambda x: x[0], _transition_at_lanes(layout, *one, gamma, horizon))


def _sample_index(layout: FrameLayout, state: BufferState, key: chex.PRNGKey) -> SlotIndex:
    age_key, env_key = jax.random.split(key)
    count = _num_sampleable(layout, state)
    age = jax.random.randint(age_key, (layout.batch_size,), 0, count)
    env = jax.random.randint(env_key, (layout.batch_size,), 0, layout.num_envs)
    bad = ~_is_transition(state, SlotIndex(_slot_of_age(layout, state, age), env))
    # An auto-reset slot's neighbours are both transitions (a game lasts > 1 step):
    # take the older one, or the newer one at the oldest end of the ring.
    age = jnp.where(bad, jnp.where(age == count - 1, age - 1, age + 1), age)
    return SlotIndex(_slot_of_age(layout, state, age), env)


def _sample(
    layout: FrameLayout, state: BufferState, key: chex.PRNGKey, gamma=None, horizon=None
) -> Transition:
    return _transition_at(layout, state, _sample_index(layout, state, key), gamma, horizon)


def _sample_lanes(
    layout: FrameLayout, state: BufferState, keys: chex.PRNGKey, gamma=None, horizon=None
) -> Transition:
    """One batch per lane from lane-stacked states; keys [lanes] (gamma, horizon [lanes])
    -> leaves [lanes, batch]."""
    index = jax.vmap(functools.partial(_sample_index, layout))(state, keys)
    return _transition_at_lanes(layout, state, index, gamma, horizon)


def make_frame_buffer(
    memory_size: int, batch_size: int, num_envs: int, n_step: int = 1
) -> "FrameReplay":
    """A frame ring of `memory_size // num_envs` time slots x `num_envs` envs.

    add(state, FrameItem) writes one time slot; sample(state, key, gamma=None,
    horizon=None) -> Transition with obs/next_obs uint8 [batch, 4, 84, 84], action int32
    [batch], reward float32, terminated bool (and, for n_step > 1, discount float32:
    gamma is then required, and an int horizon in 1..n_step caps the rewards summed).
    The buffer needs more than `reserved_slots(n_step)` filled slots to sample.
    """
    max_slots = memory_size // num_envs
    if n_step < 1:
        raise ValueError(f"n_step={n_step} must be a positive integer")
    if max_slots <= 2 * window(n_step):
        raise ValueError(
            f"memory_size={memory_size} holds only {max_slots} steps of {num_envs} envs; "
            f"need more than {2 * window(n_step)}"
        )
    if batch_size > memory_size:
        raise ValueError(f"batch_size={batch_size} is larger than the replay memory {memory_size}")

    layout = FrameLayout(max_slots, batch_size, num_envs, n_step)
    bind = functools.partial
    return FrameReplay(
        init=bind(_init, layout),
        add=_add,
        sample=bind(_sample, layout),
        add_lanes=_add_lanes,
        sample_lanes=bind(_sample_lanes, layout),
        slot_of_age=bind(_slot_of_age, layout),
        num_sampleable=bind(_num_sampleable, layout),
        is_transition=_is_transition,
        transition_at=bind(_transition_at, layout),
        sample_index=bind(_sample_index, layout),
        n_step=n_step,
    )


class FrameReplay(NamedTuple):
    """`ReplayBuffer`'s three functions, a laned sampler, and the indexing functions (tested
    directly)."""

    init: object
    add: object
    sample: object
    add_lanes: object  # (states [lanes], FrameItem [lanes, envs]) -> states
    sample_lanes: object  # (states [lanes], keys [lanes]) -> Transition [lanes, batch]
    slot_of_age: object
    num_sampleable: object
    is_transition: object
    transition_at: object
    sample_index: object
    n_step: int = 1


def laned_frames(buffer: FrameReplay) -> LaneReplay:
    """The frame replay as the training loop uses it: every lane sampled in one gather;
    an n-step replay reads each lane's `gamma` (and an `NStepView`'s horizon) to sum the
    rewards."""

    def args(hparams):
        return hparams.gamma, getattr(hparams, "horizon", None)

    return LaneReplay(
        init=buffer.init,
        add_lanes=buffer.add_lanes,
        sample=lambda state, key, hparams: buffer.sample(state, key, *args(hparams)),
        sample_lanes=lambda states, keys, hparams: buffer.sample_lanes(
            states, keys, *args(hparams)
        ),
    )
