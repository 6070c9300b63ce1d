"""DQN (Mnih et al. 2015; the paper's Algorithm 1) as pure functions.

Loss: Huber(Q(s, a) - y) averaged over the batch, with
  y = r + gamma * (1 - terminated) * Q'(s', argmax_a' Q(s', a'))   (double DQN), or
  y = r + gamma * (1 - terminated) * max_a' Q'(s', a')             (the paper's DQN).
With an n-step replay, r is the sampled discounted n-step return and the batch's
`discount` (gamma^m (1 - terminated)) replaces gamma * (1 - terminated).
The target network Q' is a copy of Q refreshed every `target_update_every` updates.
With `reset_every` > 0 the Q-network's dense layers are drawn afresh every that many
updates and Adam's state restarts, while the convolutional encoder keeps its weights
(the last-layer resets of Nikishin et al. 2022, against the primacy bias) or, with
`encoder_keep` < 1, moves that far towards a fresh draw (BBF's shrink and perturb,
Schwarzer et al. 2023). `weight_decay` > 0 adds AdamW's decoupled decay
(Loshchilov and Hutter 2019): every update also subtracts lr * weight_decay * params.
With `anneal_updates` > 0 the n-step horizon falls and the discount rises over that
many updates after the start and after every reset (BBF's annealing, Schwarzer et al.
2023: 10 -> 3 and 0.97 -> 0.997 over 10k updates): both move geometrically, the
discount through its horizon 1 / (1 - gamma), and the replay sums the rewards with them.
With `policy_average_tau` > 0 evaluation, videos and exports act with a Polyak average
of the Q-network (moved at that rate per update; restarted with the network at a reset,
since a fresh head and an old one average to neither), while training acts with the
network itself; the periodic evaluation then also plays the network itself on the same
games (recorded as `eval_return_actor`).
Actions are epsilon-greedy, epsilon falling linearly from `epsilon_start` to
`epsilon_end` over the first `explore_steps` env steps (the paper: 1 -> 0.1 over 800k).
"""

from collections.abc import Callable

import chex
import jax
import jax.numpy as jnp
import optax
from flax import linen as nn
from flax import struct

from jaxrl_hb.core.agent import Agent, apply_lr, select_tree, soft_update
from jaxrl_hb.core.trees import PyTree, Transition
from jaxrl_hb.replay.uniform import NStepView

# Adam's epsilon from Dopamine's DQN (1.5e-4, i.e. 0.01 / batch 32): the default 1e-8
# makes early updates of rarely rewarded Atari Q-values needlessly jumpy.
ADAM_EPS = 1.5e-4


# The sweepable hyperparameters, read by attribute: a struct of scalar array leaves per
# lane, generated from the settings declared with sweep=True (algos/dqn/config.py and the
# shared ones in launch/config.py): gamma, lr, epsilon_start, epsilon_end, explore_steps
# (int: env steps over which epsilon falls), learning_starts (int), memory_size (int: live
# replay capacity, read by the loop), target_update_every (int: updates between copies).
HParams = PyTree


@struct.dataclass
class DQNState:
    params: PyTree
    # Q': with a shared target (make_dqn's shared_target) Q' is Q and this copy is not
    # kept (it stays as init drew it; the leaf stays, so checkpoints keep one layout).
    target_params: PyTree
    opt_state: PyTree
    updates: chex.Array  # int32 scalar
    # The Polyak average that evaluation acts with ({}: none, evaluation acts with params).
    average_params: PyTree = struct.field(default_factory=dict)


def evaluated(state: DQNState) -> DQNState:
    """The state evaluation acts with: its network replaced by the average, if it keeps
    one (the check is on the tree's structure, so it is static under jit)."""
    return state.replace(params=state.average_params) if state.average_params else state


def without_average(state: DQNState) -> DQNState:
    """The state whose evaluation acts with the trained network itself: the average
    replaced by the params, which have its structure, so a compiled evaluation runs it
    as it is. Any leading [lanes] axis is kept."""
    return state.replace(average_params=state.params)


_adam = optax.scale_by_adam(eps=ADAM_EPS)


def epsilon_at(hparams: HParams, env_step: chex.Array) -> chex.Array:
    """Linear decay from epsilon_start to epsilon_end over explore_steps, then flat."""
    frac = jnp.clip(env_step / jnp.maximum(hparams.explore_steps, 1), 0.0, 1.0)
    return hparams.epsilon_start + frac * (hparams.epsilon_end - hparams.epsilon_start)


def td_loss(params, q_network, batch: Transition, target_q: chex.Array):
    """Mean Huber loss between Q(s, a) and fixed targets [batch]; aux: Q(s, a)."""
    q_all = q_network.apply(params, batch.obs)  # [batch, actions]
    q = jnp.take_along_axis(q_all, batch.action[:, None], axis=-1)[:, 0]
    return jnp.mean(optax.huber_loss(q, target_q)), q


def next_value(q_network, online_argmax: bool, params, target_params, next_obs) -> chex.Array:
    """[batch]: Q'(s', a*) with a* the online argmax (double DQN) or the target's.

    params, target_params: the online network's and Q''s (the same tree when shared)."""
    next_target_q = q_network.apply(target_params, next_obs)  # [batch, A]
    if online_argmax:
        next_action = jnp.argmax(q_network.apply(params, next_obs), axis=-1)
    else:
        next_action = jnp.argmax(next_target_q, axis=-1)
    return jnp.take_along_axis(next_target_q, next_action[:, None], axis=-1)[:, 0]


def td_target(batch: Transition, next_q: chex.Array, gamma: chex.Array) -> chex.Array:
    """Fixed targets [batch]: r + gamma (1 - terminated) Q', or with an n-step batch's own
    `discount` (gamma^m, 0 at a terminal) in place of gamma (1 - terminated)."""
    if batch.discount is None:
        not_done = 1.0 - batch.terminated.astype(jnp.float32)
        return jax.lax.stop_gradient(batch.reward + gamma * not_done * next_q)
    return jax.lax.stop_gradient(batch.reward + batch.discount * next_q)


def apply_gradients(
    state: DQNState,
    grads,
    hparams: HParams,
    weight_decay: float = 0.0,
    keep_target: bool = True,
) -> DQNState:
    """One Adam step at hparams.lr; the target takes the params every target_update_every.

    weight_decay: AdamW's decoupled decay, a constant (0: none, and no op is added), so
    each update also subtracts lr * weight_decay * params from every parameter.
    keep_target: False when Q' is Q (a shared target): the copy is left as it is, which
    saves a select over every parameter per update.
    """
    updates, opt_state = _adam.update(grads, state.opt_state)
    if weight_decay:
        updates = jax.tree.map(lambda u, p: u + weight_decay * p, updates, state.params)
    params = optax.apply_updates(state.params, apply_lr(updates, hparams.lr))
    count = state.updates + 1
    refresh = count % hparams.target_update_every == 0
    target = (
        select_tree(refresh, params, state.target_params) if keep_target else state.target_params
    )
    return state.replace(
        params=params,
        target_params=target,
        opt_state=opt_state,
        updates=count,
    )


def geometric_schedule(since: chex.Array, span: int, start, end) -> chex.Array:
    """float32: start * (end / start) ** min(since / span, 1), from start at 0 to end at
    `span` updates and after (start, end > 0)."""
    frac = jnp.clip(jnp.asarray(since, jnp.float32) / span, 0.0, 1.0)
    start = jnp.asarray(start, jnp.float32)
    return start * (jnp.asarray(end, jnp.float32) / start) ** frac


def annealed_view(
    since: chex.Array, span: int, n_start: int, n_end: int, gamma_start, gamma_end
) -> NStepView:
    """The horizon (int32, rounded) and discount `since` updates into an annealing of
    `span` updates: n from n_start to n_end, 1 - gamma from 1 - gamma_start to
    1 - gamma_end, each geometrically (`geometric_schedule`)."""
    horizon = jnp.round(geometric_schedule(since, span, n_start, n_end)).astype(jnp.int32)
    one_minus = geometric_schedule(since, span, 1.0 - gamma_start, 1.0 - gamma_end)
    return NStepView(gamma=1.0 - one_minus, horizon=horizon)


# The key stream of the resets' fresh draws, folded into the update's key.
RESET_STREAM = 7


def is_encoder(module_name: str) -> bool:
    """Whether a top-level module of the Q-network is its convolutional encoder (kept by
    a reset; the rest, its dense layers, are drawn afresh)."""
    return module_name.startswith("Conv")


def reset_dense_layers(params: PyTree, fresh: PyTree, encoder_keep: float = 1.0) -> PyTree:
    """params with every top-level module but the encoder's (`is_encoder`) from `fresh`,
    and the encoder's as encoder_keep * its own + (1 - encoder_keep) * fresh's (1: kept
    as it is, bit for bit; BBF's shrink and perturb takes 0.5).

    params, fresh: flax variable trees {"params": {module name: subtree}} of one network.
    """
    layers, drawn = params["params"], fresh["params"]

    def encoder(name):
        if encoder_keep == 1.0:
            return layers[name]
        return jax.tree.map(
            lambda old, new: encoder_keep * old + (1.0 - encoder_keep) * new,
            layers[name],
            drawn[name],
        )

    kept = {name: encoder(name) if is_encoder(name) else drawn[name] for name in layers}
    return {**params, "params": kept}


def make_dqn(
    q_network: nn.Module,
    obs_example: chex.Array,
    num_actions: int,
    double: bool = True,
    augment: Callable | None = None,
    shared_target: bool = False,
    reset_every: int = 0,
    encoder_keep: float = 1.0,
    weight_decay: float = 0.0,
    anneal_updates: int = 0,
    n_step: int = 1,
    n_step_final: int = 0,
    gamma_start: float = 0.0,
    policy_average_tau: float = 0.0,
):
    """Build DQN's pure functions for a Q-network mapping obs [..., *obs_shape] -> [..., A].

    obs_example: one observation without batch axis (shape and dtype for init).
    augment(key, obs [batch, ...]) -> obs: applied to s and s' with their own keys in
    every update (e.g. `augment.random_shift`); None: no augmentation.
    shared_target: the caller guarantees the target is refreshed on every update
    (target_update_every == 1), so Q' = Q: s' needs one forward pass, not two, and no
    copy of the params is kept (`DQNState.target_params` is left unused); after a reset
    Q' is the reset network from the next update on.
    reset_every: after every that many updates the dense layers are drawn afresh from
    the update's key (folded with RESET_STREAM) and Adam's state restarts: a full
    restart, since Adam's one step count cannot restart for some layers alone and fresh
    moments under an old count would make the first steps ~3x too large. The target is
    left to its own schedule. 0: never. The reset is a `lax.cond` on the update count:
    on CPU it costs 1.02x per update for one lane and 1.10x for two unrolled lanes; a
    lane vmap turns it into a select that draws fresh layers on every update, 1.3-1.4x
    there (`benchmarks/cnn_update.py --reset-every`).
    encoder_keep: at a reset the encoder becomes encoder_keep * its weights +
    (1 - encoder_keep) * the fresh draw's (`reset_dense_layers`); 1: kept.
    weight_decay: AdamW's decoupled decay per update (`apply_gradients`); 0: none.
    anneal_updates: updates after the start and after each reset over which the replay's
    horizon falls from n_step to n_step_final (0: kept at n_step) and the discount rises
    from gamma_start to hparams.gamma (0: gamma throughout); `replay_view` gives both.
    0: no annealing, no `replay_view`.
    policy_average_tau: the rate of the average that `greedy` and evaluation (`evaluated`)
    act with, moved after every update; 0: none, they act with the network itself.
    """

    def init(key: chex.PRNGKey, hparams: HParams) -> DQNState:
        del hparams
        params = q_network.init(key, obs_example[None])
        return DQNState(
            params=params,
            target_params=params,
            opt_state=_adam.init(params),
            updates=jnp.zeros((), jnp.int32),
            average_params=params if policy_average_tau else {},
        )

    def argmax_q(params, obs: chex.Array) -> chex.Array:
        return jnp.argmax(q_network.apply(params, obs), axis=-1).astype(jnp.int32)

    def greedy(state: DQNState, obs: chex.Array) -> chex.Array:
        """Greedy actions [envs] of the network evaluation acts with (`evaluated`)."""
        return argmax_q(evaluated(state).params, obs)

    def act(state: DQNState, obs, key, hparams: HParams, env_step) -> chex.Array:
        """Epsilon-greedy actions [envs] for obs [envs, ...], by the network itself
        (evaluation passes `evaluated(state)`)."""
        explore_key, action_key = jax.random.split(key)
        n = obs.shape[0]
        random_action = jax.random.randint(action_key, (n,), 0, num_actions, jnp.int32)
        explore = jax.random.uniform(explore_key, (n,)) < epsilon_at(hparams, env_step)
        return jnp.where(explore, random_action, argmax_q(state.params, obs))

    online_argmax = double and not shared_target

    def replay_view(state: DQNState, hparams: HParams) -> NStepView:
        # Updates since the last reset (a reset lands when the count reaches a multiple).
        since = state.updates % reset_every if reset_every else state.updates
        return annealed_view(
            since,
            anneal_updates,
            n_step,
            n_step_final or n_step,
            gamma_start or hparams.gamma,
            hparams.gamma,
        )

    def discount(state: DQNState, hparams: HParams) -> chex.Array:
        """The one-step targets' gamma (an n-step batch brings its own discount)."""
        return replay_view(state, hparams).gamma if anneal_updates else hparams.gamma

    def update(state: DQNState, batch: Transition, hparams: HParams, key: chex.PRNGKey):
        # Without augmentation DQN's update is deterministic given the batch.
        if augment is not None:
            obs_key, next_key = jax.random.split(key)
            batch = batch.replace(
                obs=augment(obs_key, batch.obs), next_obs=augment(next_key, batch.next_obs)
            )
        target_params = state.params if shared_target else state.target_params
        next_q = next_value(q_network, online_argmax, state.params, target_params, batch.next_obs)
        target_q = td_target(batch, next_q, discount(state, hparams))
        (loss, q), grads = jax.value_and_grad(td_loss, has_aux=True)(
            state.params, q_network, batch, target_q
        )
        state = apply_gradients(state, grads, hparams, weight_decay, not shared_target)
        if policy_average_tau:
            average = soft_update(state.average_params, state.params, policy_average_tau)
            state = state.replace(average_params=average)
        if reset_every:
            state = jax.lax.cond(
                state.updates % reset_every == 0,
                lambda s: reset(s, jax.random.fold_in(key, RESET_STREAM)),
                lambda s: s,
                state,
            )
        return state, {"loss": loss, "q_mean": jnp.mean(q)}

    def reset(state: DQNState, key: chex.PRNGKey) -> DQNState:
        fresh = q_network.init(key, obs_example[None])
        params = reset_dense_layers(state.params, fresh, encoder_keep)
        state = state.replace(params=params, opt_state=_adam.init(params))
        return state.replace(average_params=params) if policy_average_tau else state

    return Agent(
        init=init,
        act=act,
        greedy=greedy,
        update=update,
        exploration=epsilon_at,
        replay_view=replay_view if anneal_updates else None,
        without_average=without_average if policy_average_tau else None,
    )
