"""DDPG (Lillicrap et al. 2016; the paper's Algorithm 2) as pure functions, with TD3's
three fixes for value over-estimation available as options (Fujimoto et al. 2018).

Critic: minimise (y - Q_i(s, a))^2 for each of `num_critics` critics, with
  y = r + gamma * (1 - terminated) * min_i Q'_i(s', clip(mu'(s') + eps)),
  eps = clip(N(0, target_noise^2), -target_noise_clip, target_noise_clip).
Actor: maximise Q_0(s, mu(s)), every `policy_delay`-th update, when targets also move
by Polyak averaging with rate tau. Plain DDPG is num_critics=1, target_noise=0,
policy_delay=1. Truncated episodes bootstrap (only `terminated` cuts the target).
"""

from collections.abc import Sequence

import chex
import jax
import jax.numpy as jnp
import optax
from flax import struct

from jaxrl_hb.agent import Agent, apply_lr, select_tree
from jaxrl_hb.algos.ddpg.networks import Actor, Critic
from jaxrl_hb.types import PyTree, Transition


@struct.dataclass
class DDPGHParams:
    """Sweepable hyperparameters: every field is an array leaf (scalar per lane)."""

    gamma: chex.Array
    tau: chex.Array
    actor_lr: chex.Array
    critic_lr: chex.Array
    exploration_noise: chex.Array  # std of Gaussian action noise, in action units
    learning_starts: chex.Array  # env steps of uniform random actions before the policy acts
    memory_size: chex.Array  # live replay capacity (<= the allocation); read by the loop
    target_noise: chex.Array  # std of the noise on target actions (0: plain DDPG)
    target_noise_clip: chex.Array  # that noise is clipped to +-this


@struct.dataclass
class DDPGState:
    actor_params: PyTree
    critic_params: PyTree  # leaves [num_critics, ...]
    target_actor_params: PyTree
    target_critic_params: PyTree  # leaves [num_critics, ...]
    actor_opt_state: PyTree
    critic_opt_state: PyTree
    updates: chex.Array  # int32 scalar: gradient updates done


# Adam without its learning rate: the rate is applied from hparams inside `update`, so
# it stays an array leaf that a sweep can vary instead of a constant frozen in a closure.
_adam = optax.scale_by_adam()


def soft_update(target: PyTree, online: PyTree, tau: chex.Array) -> PyTree:
    """Polyak averaging: target <- tau * online + (1 - tau) * target."""
    return jax.tree.map(lambda t, o: tau * o + (1.0 - tau) * t, target, online)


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
) -> Agent:
    """Build DDPG's pure functions for the given (static) network shapes.

    policy_delay is static because it shapes the computation: `update_block` runs
    policy_delay critic steps and one actor step, so no actor gradient is thrown away.
    """
    actor = Actor(tuple(actor_hidden), action_dim, action_low, action_high)
    critic = Critic(tuple(critic_hidden), critic_layer_norm)

    def init(key: chex.PRNGKey, hparams: DDPGHParams) -> DDPGState:
        del hparams
        actor_key, critic_key = jax.random.split(key)
        obs = jnp.zeros((1, obs_dim))
        action = jnp.zeros((1, action_dim))
        actor_params = actor.init(actor_key, obs)
        critic_keys = jax.random.split(critic_key, num_critics)
        critic_params = jax.vmap(lambda k: critic.init(k, obs, action))(critic_keys)
        return DDPGState(
            actor_params=actor_params,
            critic_params=critic_params,
            target_actor_params=actor_params,
            target_critic_params=critic_params,
            actor_opt_state=_adam.init(actor_params),
            critic_opt_state=_adam.init(critic_params),
            updates=jnp.zeros((), jnp.int32),
        )

    def greedy(state: DDPGState, obs: chex.Array) -> chex.Array:
        return actor.apply(state.actor_params, obs)

    def act(state: DDPGState, obs, key, hparams: DDPGHParams, env_step) -> chex.Array:
        """Uniform random before learning_starts, then mu(s) + N(0, noise^2), clipped."""
        uniform_key, noise_key = jax.random.split(key)
        shape = obs.shape[:-1] + (action_dim,)
        random_action = jax.random.uniform(
            uniform_key, shape, minval=action_low, maxval=action_high
        )
        noise = hparams.exploration_noise * jax.random.normal(noise_key, shape)
        policy_action = jnp.clip(greedy(state, obs) + noise, action_low, action_high)
        return jnp.where(env_step < hparams.learning_starts, random_action, policy_action)

    def critic_step(state: DDPGState, batch: Transition, hparams: DDPGHParams, key):
        """One critic step on `batch`; key drives the target-policy smoothing noise.

        Returns (critic_params, critic_opt_state, critic_loss, q [batch] of critic 0).
        """
        next_action = actor.apply(state.target_actor_params, batch.next_obs)
        eps = hparams.target_noise * jax.random.normal(key, next_action.shape)
        eps = jnp.clip(eps, -hparams.target_noise_clip, hparams.target_noise_clip)
        next_action = jnp.clip(next_action + eps, action_low, action_high)
        next_q = jnp.min(
            ensemble_q(critic, state.target_critic_params, batch.next_obs, next_action), axis=0
        )
        target_q = jax.lax.stop_gradient(td_target(batch, next_q, hparams.gamma))
        (c_loss, q), c_grads = jax.value_and_grad(critic_loss, has_aux=True)(
            state.critic_params, critic, target_q, batch
        )
        c_updates, critic_opt_state = _adam.update(c_grads, state.critic_opt_state)
        critic_params = optax.apply_updates(
            state.critic_params, apply_lr(c_updates, hparams.critic_lr)
        )
        return critic_params, critic_opt_state, c_loss, q

    def actor_step(state: DDPGState, obs: chex.Array, hparams: DDPGHParams):
        """One actor step against critic 0 of `state` (already updated) on obs [batch, obs_dim].

        Returns (actor_params, actor_opt_state, actor_loss).
        """
        a_loss, a_grads = jax.value_and_grad(actor_loss)(
            state.actor_params, actor, critic, state.critic_params, obs
        )
        a_updates, actor_opt_state = _adam.update(a_grads, state.actor_opt_state)
        actor_params = optax.apply_updates(
            state.actor_params, apply_lr(a_updates, hparams.actor_lr)
        )
        return actor_params, actor_opt_state, a_loss

    def with_targets_moved(state: DDPGState, hparams: DDPGHParams) -> DDPGState:
        return state.replace(
            target_actor_params=soft_update(
                state.target_actor_params, state.actor_params, hparams.tau
            ),
            target_critic_params=soft_update(
                state.target_critic_params, state.critic_params, hparams.tau
            ),
        )

    def update(state: DDPGState, batch: Transition, hparams: DDPGHParams, key: chex.PRNGKey):
        """One critic step and, on every policy_delay-th call, actor and target steps.

        The reference semantics of one update. The actor's step is computed on every
        call and kept by a select (a branch under vmap is a select anyway), so the
        training loop uses `update_block` instead, which computes it only where kept.
        """
        critic_params, critic_opt_state, c_loss, q = critic_step(state, batch, hparams, key)
        stepped = state.replace(critic_params=critic_params, critic_opt_state=critic_opt_state)
        actor_params, actor_opt_state, a_loss = actor_step(stepped, batch.obs, hparams)
        moved = with_targets_moved(
            stepped.replace(actor_params=actor_params, actor_opt_state=actor_opt_state), hparams
        )
        move = (state.updates + 1) % policy_delay == 0
        new_state = select_tree(move, moved, stepped).replace(updates=state.updates + 1)
        metrics = {"critic_loss": c_loss, "actor_loss": a_loss, "q_mean": jnp.mean(q)}
        return new_state, metrics

    def update_block(state: DDPGState, batches: Transition, hparams: DDPGHParams, keys):
        """`policy_delay` updates in a row: that many critic steps, then one actor and target
        step; equal to as many `update` calls when state.updates % policy_delay == 0.

        batches: Transition with leaves [policy_delay, batch, ...]; keys [policy_delay].
        Metrics: critic loss and Q averaged over the block's critic steps, the actor loss of
        its one actor step.
        """
        losses, q_means = [], []
        for i in range(policy_delay):  # unrolled: policy_delay is small and static
            batch = jax.tree.map(lambda x, i=i: x[i], batches)
            critic_params, critic_opt_state, c_loss, q = critic_step(state, batch, hparams, keys[i])
            state = state.replace(
                critic_params=critic_params,
                critic_opt_state=critic_opt_state,
                updates=state.updates + 1,
            )
            losses.append(c_loss)
            q_means.append(jnp.mean(q))
        actor_params, actor_opt_state, a_loss = actor_step(state, batch.obs, hparams)
        state = with_targets_moved(
            state.replace(actor_params=actor_params, actor_opt_state=actor_opt_state), hparams
        )
        metrics = {
            "critic_loss": jnp.mean(jnp.stack(losses)),
            "actor_loss": a_loss,
            "q_mean": jnp.mean(jnp.stack(q_means)),
        }
        return state, metrics

    return Agent(
        init=init,
        act=act,
        greedy=greedy,
        update=update,
        update_block=update_block,
        block_size=policy_delay,
    )
