"""DDPG (Lillicrap et al. 2016; the paper's Algorithm 2) as pure functions, with TD3's
three fixes for value over-estimation available as options (Fujimoto et al. 2018).

Critic: minimise (y - Q_i(s, a))^2 for each of `num_critics` critics, with
  y = r + gamma * (1 - terminated) * min_i Q'_i(s', clip(mu'(s') + eps)),
  eps = clip(N(0, target_noise^2), -target_noise_clip, target_noise_clip).
Actor: maximise Q_0(s, mu(s)), every `policy_delay`-th update, when targets also move
by Polyak averaging with rate tau. Plain DDPG is num_critics=1, target_noise=0,
policy_delay=1. Truncated episodes bootstrap (only `terminated` cuts the target).

With `batch_renorm` the agent is CrossQ-style (Bhatt et al. 2024, on this deterministic
actor): batch renormalisation in actor and critic and no target networks; the critic
sees (s, a) and (s', a') in one joint pass, so both share its batch statistics, with
the target half under a stop-gradient:
  y = r + gamma * (1 - terminated) * min_i sg(Q_i(s', clip(mu(s') + eps))).
With `actor_average_tau` > 0 it also keeps a Polyak average of the actor (in the
state's otherwise unused `target_actor_params`) that only greedy evaluation, videos and
exports use: training, exploration and the targets stay on the actor itself.

With `hyperspherical` it is TD3 on SimbaV2-style networks (Lee et al. 2025): inputs
normalised by running statistics, features and weights kept on the unit sphere
(`core/hyperspherical.py`), the critic's scalar head in units of its running reward RMS.
"""

import functools
from collections.abc import Callable, Sequence
from typing import NamedTuple

import chex
import jax
import jax.numpy as jnp
import optax
from flax import struct

from jaxrl_hb.algos.ddpg.networks import (
    Actor,
    Critic,
    HyperActor,
    HyperCritic,
    RenormActor,
    RenormCritic,
)
from jaxrl_hb.core.agent import Agent, apply_lr, select_tree, soft_update
from jaxrl_hb.core.hyperspherical import project_hyper_kernels
from jaxrl_hb.core.networks import unit_norm_hidden_layers
from jaxrl_hb.core.trees import PyTree, Transition

# The sweepable hyperparameters, read by attribute: a struct of scalar array leaves per
# lane, generated from the settings declared with sweep=True (algos/ddpg/config.py and
# the shared ones in launch/config.py): gamma, tau, actor_lr, critic_lr,
# exploration_noise (std of Gaussian action noise, action units), learning_starts (env
# steps of uniform random actions), memory_size (live replay capacity, read by the loop),
# target_noise (std of the noise on target actions; 0: plain DDPG), target_noise_clip.
HParams = PyTree


@struct.dataclass
class DDPGState:
    actor_params: PyTree
    critic_params: PyTree  # leaves [num_critics, ...]
    target_actor_params: PyTree
    target_critic_params: PyTree  # leaves [num_critics, ...]
    actor_opt_state: PyTree
    critic_opt_state: PyTree
    updates: chex.Array  # int32 scalar: gradient updates done


def ensemble_q(critic, critic_params, obs, action) -> chex.Array:
    """Q of every critic in the ensemble: [num_critics, batch]."""
    return jax.vmap(lambda p: critic.apply(p, obs, action))(critic_params)


def critic_loss(critic_params, critic, target_q, batch: Transition):
    """Sum over critics of the mean squared Bellman error to fixed targets [batch]."""
    q = ensemble_q(critic, critic_params, batch.obs, batch.action)
    return jnp.sum(jnp.mean(jnp.square(q - target_q[None]), axis=-1)), q[0]


def actor_loss(actor_params, actor, critic, critic_params, obs):
    """-Q_0(s, mu(s)) averaged over the batch (deterministic policy gradient)."""
    first_critic = jax.tree.map(lambda x: x[0], critic_params)
    return -jnp.mean(critic.apply(first_critic, obs, actor.apply(actor_params, obs)))


def td_target(batch: Transition, next_q: chex.Array, gamma: chex.Array) -> chex.Array:
    """y = r + gamma * (1 - terminated) * Q'(s', a'). [batch]."""
    return batch.reward + gamma * (1.0 - batch.terminated.astype(jnp.float32)) * next_q


class Learner(NamedTuple):
    """The parts in which TD3/DDPG and its CrossQ-style variant differ (`make_ddpg`).

    init(key) -> DDPGState; policy(state, obs [..., obs_dim]) -> mu(s) [..., action_dim];
    critic_step(state, batch, hparams, key) -> (state, critic loss, Q_0 [batch]);
    actor_step(state, obs [batch, obs_dim], hparams) -> (state, actor loss), targets moved;
    greedy(state, obs) -> the evaluated action [..., action_dim].
    """

    init: Callable
    policy: Callable
    critic_step: Callable
    actor_step: Callable
    greedy: Callable


def adam_step(grads, opt_state, params, lr, adam):
    """One Adam step with the rate from hparams (sweepable), not frozen into the optimizer."""
    updates, opt_state = adam.update(grads, opt_state)
    return optax.apply_updates(params, apply_lr(updates, lr)), opt_state


def smoothed_next_action(policy, state, batch: Transition, hparams: HParams, key, low, high):
    """mu(s') + clip(N(0, target_noise^2), +-target_noise_clip), clipped to the box."""
    next_action = policy(state, batch.next_obs)
    eps = hparams.target_noise * jax.random.normal(key, next_action.shape)
    eps = jnp.clip(eps, -hparams.target_noise_clip, hparams.target_noise_clip)
    return jnp.clip(next_action + eps, low, high)


def init_networks(key, actor, critic, obs_dim: int, action_dim: int, num_critics: int):
    """(actor variables, critic variables with leaves [num_critics, ...]) for one key."""
    actor_key, critic_key = jax.random.split(key)
    obs = jnp.zeros((1, obs_dim))
    action = jnp.zeros((1, action_dim))
    critic_keys = jax.random.split(critic_key, num_critics)
    critic_vars = jax.vmap(lambda k: critic.init(k, obs, action))(critic_keys)
    return actor.init(actor_key, obs), critic_vars


def td3_state(key, actor, critic, shapes: tuple, adam, trained=lambda v: v) -> DDPGState:
    """A fresh state of a learner with target networks: the targets start as copies of
    the networks, the optimizers on `trained(variables)` (the variables themselves, or
    their "params" where they carry batch statistics). shapes: (obs_dim, action_dim,
    num_critics)."""
    actor_vars, critic_vars = init_networks(key, actor, critic, *shapes)
    return DDPGState(
        actor_params=actor_vars,
        critic_params=critic_vars,
        target_actor_params=actor_vars,
        target_critic_params=critic_vars,
        actor_opt_state=adam.init(trained(actor_vars)),
        critic_opt_state=adam.init(trained(critic_vars)),
        updates=jnp.zeros((), jnp.int32),
    )


def td3_target_q(actor, critic, state, batch: Transition, hparams: HParams, key, low, high):
    """TD3's fixed target [batch]: r + gamma * (1 - terminated) * min_i Q'_i(s', a') with
    a' the target actor's smoothed action (no gradient)."""
    target_policy = lambda s, obs: actor.apply(s.target_actor_params, obs)  # noqa: E731
    next_action = smoothed_next_action(target_policy, state, batch, hparams, key, low, high)
    next_q = jnp.min(
        ensemble_q(critic, state.target_critic_params, batch.next_obs, next_action), axis=0
    )
    return jax.lax.stop_gradient(td_target(batch, next_q, hparams.gamma))


def with_targets_moved(state: DDPGState, hparams: HParams) -> DDPGState:
    """Both target networks moved towards the networks by Polyak averaging at tau."""
    return state.replace(
        target_actor_params=soft_update(state.target_actor_params, state.actor_params, hparams.tau),
        target_critic_params=soft_update(
            state.target_critic_params, state.critic_params, hparams.tau
        ),
    )


def make_td3_learner(actor, critic, obs_dim, action_dim, num_critics, low, high, adam):
    """DDPG with TD3's options: target networks moved by Polyak averaging."""

    def init(key: chex.PRNGKey) -> DDPGState:
        return td3_state(key, actor, critic, (obs_dim, action_dim, num_critics), adam)

    def policy(state: DDPGState, obs):
        return actor.apply(state.actor_params, obs)

    def critic_step(state: DDPGState, batch: Transition, hparams: HParams, key):
        target_q = td3_target_q(actor, critic, state, batch, hparams, key, low, high)
        (c_loss, q), c_grads = jax.value_and_grad(critic_loss, has_aux=True)(
            state.critic_params, critic, target_q, batch
        )
        critic_params, critic_opt_state = adam_step(
            c_grads, state.critic_opt_state, state.critic_params, hparams.critic_lr, adam
        )
        state = state.replace(critic_params=critic_params, critic_opt_state=critic_opt_state)
        return state, c_loss, q

    def actor_step(state: DDPGState, obs: chex.Array, hparams: HParams):
        a_loss, a_grads = jax.value_and_grad(actor_loss)(
            state.actor_params, actor, critic, state.critic_params, obs
        )
        actor_params, actor_opt_state = adam_step(
            a_grads, state.actor_opt_state, state.actor_params, hparams.actor_lr, adam
        )
        state = state.replace(actor_params=actor_params, actor_opt_state=actor_opt_state)
        return with_targets_moved(state, hparams), a_loss

    return Learner(init, policy, critic_step, actor_step, greedy=policy)


def crossq_critic_loss(params, critic, stats, joint_obs, joint_action, batch, hparams):
    """CrossQ's critic loss: one batch-renormed pass over [s; s'] with [a; a'], the TD
    target from the s' half (stop-gradient, min over critics); aux (Q(s, a) of the first
    critic [batch], the updated batch statistics)."""

    def one(variables):
        return critic.apply(variables, joint_obs, joint_action, train=True, mutable=["batch_stats"])

    size = batch.obs.shape[0]
    q_joint, updated = jax.vmap(one)({"params": params, "batch_stats": stats})
    q, next_q = q_joint[:, :size], q_joint[:, size:]  # [num_critics, batch] each
    next_q = jax.lax.stop_gradient(jnp.min(next_q, axis=0))
    target_q = td_target(batch, next_q, hparams.gamma)
    total = jnp.sum(jnp.mean(jnp.square(q - target_q[None]), axis=-1))
    return total, (q[0], updated["batch_stats"])


def crossq_actor_loss(params, actor, critic, stats, first_critic, obs):
    """-mean Q_1(s, mu(s)) with the actor in training mode (its batch renorm, or its
    running input statistics, move); aux: its updated batch statistics."""
    action, updated = actor.apply(
        {"params": params, "batch_stats": stats}, obs, train=True, mutable=["batch_stats"]
    )
    q = critic.apply(first_critic, obs, action, train=False)
    return -jnp.mean(q), updated["batch_stats"]


def step_variables(grads, opt_state, variables, new_stats, lr, adam, project):
    """One Adam step on a network's variables["params"], `project` applied to the result
    and its batch statistics replaced by `new_stats`: (variables, opt_state)."""
    params, opt_state = adam_step(grads, opt_state, variables["params"], lr, adam)
    return {"params": project(params), "batch_stats": new_stats}, opt_state


def with_critic_stepped(state: DDPGState, grads, new_stats, hparams: HParams, adam, project):
    """The state with the critic's variables stepped by `step_variables` (its rate
    hparams.critic_lr), where the critic carries batch statistics."""
    critic_vars, opt_state = step_variables(
        grads,
        state.critic_opt_state,
        state.critic_params,
        new_stats,
        hparams.critic_lr,
        adam,
        project,
    )
    return state.replace(critic_params=critic_vars, critic_opt_state=opt_state)


def actor_variables_step(state: DDPGState, obs, hparams: HParams, actor, critic, adam, project):
    """The actor's step where both networks carry batch statistics (the CrossQ-style and
    hyperspherical learners): the gradient of `crossq_actor_loss` against the first
    critic, then `step_variables`. -> (actor variables, actor opt state, actor loss)."""
    first_critic = jax.tree.map(lambda x: x[0], state.critic_params)
    stats = state.actor_params["batch_stats"]
    (a_loss, new_stats), grads = jax.value_and_grad(crossq_actor_loss, has_aux=True)(
        state.actor_params["params"], actor, critic, stats, first_critic, obs
    )
    actor_vars, opt_state = step_variables(
        grads, state.actor_opt_state, state.actor_params, new_stats, hparams.actor_lr, adam, project
    )
    return actor_vars, opt_state, a_loss


def make_crossq_learner(
    actor,
    critic,
    obs_dim,
    action_dim,
    num_critics,
    low,
    high,
    adam,
    weight_norm=False,
    actor_average_tau=0.0,
):
    """The CrossQ-style variant: batch renorm, no target networks, one joint critic pass.

    actor_params / critic_params hold flax variables {"params", "batch_stats"} (critics'
    leaves [num_critics, ...]); the optimizers see "params" only; no targets are kept.
    weight_norm: after every step, the hidden layers' weights go back to unit norm per
    unit (`unit_norm_hidden_layers`), in both networks.
    actor_average_tau > 0: target_actor_params is a Polyak average of the actor's
    variables (parameters and batch statistics, `soft_update`), moved at this rate
    on every actor step, and `greedy` acts with it; 0: no average is kept ({}).
    """

    def normalised(params, network):
        if not weight_norm:
            return params
        return unit_norm_hidden_layers(params, len(network.hidden))

    def init(key: chex.PRNGKey) -> DDPGState:
        actor_vars, critic_vars = init_networks(
            key, actor, critic, obs_dim, action_dim, num_critics
        )
        actor_vars = {**actor_vars, "params": normalised(actor_vars["params"], actor)}
        critic_vars = {**critic_vars, "params": normalised(critic_vars["params"], critic)}
        return DDPGState(
            actor_params=actor_vars,
            critic_params=critic_vars,
            target_actor_params=actor_vars if actor_average_tau else {},
            target_critic_params={},
            actor_opt_state=adam.init(actor_vars["params"]),
            critic_opt_state=adam.init(critic_vars["params"]),
            updates=jnp.zeros((), jnp.int32),
        )

    def policy(state: DDPGState, obs):
        return actor.apply(state.actor_params, obs, train=False)

    def critic_step(state: DDPGState, batch: Transition, hparams: HParams, key):
        next_action = smoothed_next_action(policy, state, batch, hparams, key, low, high)
        joint_obs = jnp.concatenate([batch.obs, batch.next_obs])
        joint_action = jnp.concatenate([batch.action, next_action])
        stats = state.critic_params["batch_stats"]
        (c_loss, (q, new_stats)), grads = jax.value_and_grad(crossq_critic_loss, has_aux=True)(
            state.critic_params["params"], critic, stats, joint_obs, joint_action, batch, hparams
        )
        state = with_critic_stepped(
            state, grads, new_stats, hparams, adam, lambda p: normalised(p, critic)
        )
        return state, c_loss, q

    def actor_step(state: DDPGState, obs: chex.Array, hparams: HParams):
        actor_vars, actor_opt_state, a_loss = actor_variables_step(
            state, obs, hparams, actor, critic, adam, lambda p: normalised(p, actor)
        )
        average = state.target_actor_params
        if actor_average_tau:
            average = soft_update(average, actor_vars, actor_average_tau)
        state = state.replace(
            actor_params=actor_vars, actor_opt_state=actor_opt_state, target_actor_params=average
        )
        return state, a_loss

    def averaged_policy(state: DDPGState, obs):
        return actor.apply(state.target_actor_params, obs, train=False)

    greedy = averaged_policy if actor_average_tau else policy
    return Learner(init, policy, critic_step, actor_step, greedy)


def hyper_critic_loss(params, critic, stats, batch, target_q):
    """Sum over critics of the mean squared Bellman error of hyperspherical critics, in
    training mode (their running statistics move on the batch's obs and rewards); aux:
    (Q_0 [batch], the updated statistics)."""

    def one(variables):
        return critic.apply(
            variables, batch.obs, batch.action, batch.reward, train=True, mutable=["batch_stats"]
        )

    q, updated = jax.vmap(one)({"params": params, "batch_stats": stats})  # q [critics, batch]
    total = jnp.sum(jnp.mean(jnp.square(q - target_q[None]), axis=-1))
    return total, (q[0], updated["batch_stats"])


def make_hyper_learner(actor, critic, obs_dim, action_dim, num_critics, low, high, adam):
    """TD3 on SimbaV2-style hyperspherical networks (`core/hyperspherical.py`).

    As `make_td3_learner` (Polyak-averaged targets, twin critics, smoothed target
    actions, delayed actor), but actor_params / critic_params hold flax variables
    {"params", "batch_stats"}: the running input statistics, moved by each network's
    training pass, travel with the weights into the targets. The optimizers see
    "params" only, and after every step each unit-norm kernel is projected back onto
    the sphere (`project_hyper_kernels`).
    """

    def init(key: chex.PRNGKey) -> DDPGState:
        shapes = (obs_dim, action_dim, num_critics)
        return td3_state(key, actor, critic, shapes, adam, trained=lambda v: v["params"])

    def policy(state: DDPGState, obs):
        return actor.apply(state.actor_params, obs)

    def critic_step(state: DDPGState, batch: Transition, hparams: HParams, key):
        target_q = td3_target_q(actor, critic, state, batch, hparams, key, low, high)
        stats = state.critic_params["batch_stats"]
        (c_loss, (q, new_stats)), grads = jax.value_and_grad(hyper_critic_loss, has_aux=True)(
            state.critic_params["params"], critic, stats, batch, target_q
        )
        state = with_critic_stepped(state, grads, new_stats, hparams, adam, project_hyper_kernels)
        return state, c_loss, q

    def actor_step(state: DDPGState, obs: chex.Array, hparams: HParams):
        # The actor's own statistics move on its batch, as batch renorm's do in CrossQ.
        actor_vars, actor_opt_state, a_loss = actor_variables_step(
            state, obs, hparams, actor, critic, adam, project_hyper_kernels
        )
        state = state.replace(actor_params=actor_vars, actor_opt_state=actor_opt_state)
        return with_targets_moved(state, hparams), a_loss

    return Learner(init, policy, critic_step, actor_step, greedy=policy)


def _act(
    learner: Learner, limits: tuple, state: DDPGState, obs, key, hparams: HParams, env_step
) -> chex.Array:
    """Uniform random before learning_starts, then mu(s) + N(0, noise^2), clipped."""
    action_dim, action_low, action_high = limits
    uniform_key, noise_key = jax.random.split(key)
    shape = obs.shape[:-1] + (action_dim,)
    random_action = jax.random.uniform(uniform_key, shape, minval=action_low, maxval=action_high)
    noise = hparams.exploration_noise * jax.random.normal(noise_key, shape)
    policy_action = jnp.clip(learner.policy(state, obs) + noise, action_low, action_high)
    return jnp.where(env_step < hparams.learning_starts, random_action, policy_action)


def _update(
    learner: Learner,
    policy_delay: int,
    state: DDPGState,
    batch: Transition,
    hparams: HParams,
    key: chex.PRNGKey,
):
    """One critic step and, on every policy_delay-th call, actor and target steps.

    The reference semantics of one update. The actor's step is computed on every
    call and kept by a select (a branch under vmap is a select anyway), so the
    training loop uses `update_block` instead, which computes it only where kept.
    """
    stepped, c_loss, q = learner.critic_step(state, batch, hparams, key)
    moved, a_loss = learner.actor_step(stepped, batch.obs, hparams)
    move = (state.updates + 1) % policy_delay == 0
    new_state = select_tree(move, moved, stepped).replace(updates=state.updates + 1)
    metrics = {"critic_loss": c_loss, "actor_loss": a_loss, "q_mean": jnp.mean(q)}
    return new_state, metrics


def _update_block(
    learner: Learner, policy_delay: int, state: DDPGState, batches: Transition, hparams, keys
):
    """`policy_delay` updates in a row: that many critic steps, then one actor and target
    step; equal to as many `update` calls when state.updates % policy_delay == 0.

    batches: Transition with leaves [policy_delay, batch, ...]; keys [policy_delay].
    Metrics: critic loss and Q averaged over the block's critic steps, the actor loss of
    its one actor step.
    """
    losses, q_means = [], []
    for i in range(policy_delay):  # unrolled: policy_delay is small and static
        batch = jax.tree.map(lambda x, i=i: x[i], batches)
        state, c_loss, q = learner.critic_step(state, batch, hparams, keys[i])
        state = state.replace(updates=state.updates + 1)
        losses.append(c_loss)
        q_means.append(jnp.mean(q))
    state, a_loss = learner.actor_step(state, batch.obs, hparams)
    metrics = {
        "critic_loss": jnp.mean(jnp.stack(losses)),
        "actor_loss": a_loss,
        "q_mean": jnp.mean(jnp.stack(q_means)),
    }
    return state, metrics


def make_ddpg(
    obs_dim: int,
    action_dim: int,
    actor_hidden: Sequence[int],
    critic_hidden: Sequence[int],
    critic_layer_norm: bool = False,
    action_low: float = -1.0,
    action_high: float = 1.0,
    num_critics: int = 1,
    policy_delay: int = 1,
    batch_renorm: bool = False,
    batch_renorm_momentum: float = 0.01,
    batch_renorm_warmup: int = 100_000,
    adam_beta1: float = 0.9,
    weight_norm: bool = False,
    actor_average_tau: float = 0.0,
    hyperspherical: bool = False,
) -> Agent:
    """Build DDPG's pure functions for the given (static) network shapes.

    policy_delay is static because it shapes the computation: `update_block` runs
    policy_delay critic steps and one actor step, so no actor gradient is thrown away.
    batch_renorm switches to the CrossQ-style learner (module docstring); weight_norm
    (with it only) keeps its hidden layers' weights at unit norm per unit, and
    actor_average_tau (with it only) has greedy actions come from an averaged actor.
    hyperspherical switches to TD3 on SimbaV2-style networks (`make_hyper_learner`).
    """
    # Adam without its learning rate: the rate is applied from hparams inside the steps,
    # so it stays an array leaf that a sweep can vary instead of a constant in a closure.
    adam = optax.scale_by_adam(b1=adam_beta1)
    shapes = (obs_dim, action_dim, num_critics, action_low, action_high, adam)
    if batch_renorm:
        renorm = dict(momentum=batch_renorm_momentum, warmup_steps=batch_renorm_warmup)
        actor = RenormActor(tuple(actor_hidden), action_dim, action_low, action_high, **renorm)
        critic = RenormCritic(tuple(critic_hidden), **renorm)
        learner = make_crossq_learner(
            actor, critic, *shapes, weight_norm=weight_norm, actor_average_tau=actor_average_tau
        )
    elif hyperspherical:
        actor = HyperActor(tuple(actor_hidden), action_dim, action_low, action_high)
        learner = make_hyper_learner(actor, HyperCritic(tuple(critic_hidden)), *shapes)
    else:
        actor = Actor(tuple(actor_hidden), action_dim, action_low, action_high)
        critic = Critic(tuple(critic_hidden), critic_layer_norm)
        learner = make_td3_learner(actor, critic, *shapes)

    return Agent(
        init=lambda key, hparams: learner.init(key),
        act=functools.partial(_act, learner, (action_dim, action_low, action_high)),
        greedy=learner.greedy,
        update=functools.partial(_update, learner, policy_delay),
        update_block=functools.partial(_update_block, learner, policy_delay),
        block_size=policy_delay,
        without_average=_without_average if batch_renorm and actor_average_tau else None,
    )


def _without_average(state: DDPGState) -> DDPGState:
    """The state whose averaged greedy policy acts as the trained actor: the average
    (`target_actor_params`) replaced by the actor's own variables, which have its
    structure, shapes and placement, so an evaluation compiled for the state runs it
    without compiling again. Any leading [lanes] axis is kept."""
    return state.replace(target_actor_params=state.actor_params)
