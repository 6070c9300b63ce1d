"""DDPG's networks: a deterministic tanh actor and an MLP critic Q(s, a)."""

from collections.abc import Sequence

import flax.linen as nn
import jax.numpy as jnp

from jaxrl_hb.core.networks import MLP, RenormMLP


class Actor(nn.Module):
    """Deterministic policy mu(s): [..., obs_dim] -> [..., action_dim] in the action box."""

    hidden: Sequence[int]
    action_dim: int
    action_low: float = -1.0
    action_high: float = 1.0

    @nn.compact
    def __call__(self, obs):
        raw = MLP(self.hidden, self.action_dim)(obs)
        scale = (self.action_high - self.action_low) / 2.0
        center = (self.action_high + self.action_low) / 2.0
        return center + scale * nn.tanh(raw)


class Critic(nn.Module):
    """Q(s, a): ([..., obs_dim], [..., action_dim]) -> [...]."""

    hidden: Sequence[int]
    layer_norm: bool = False

    @nn.compact
    def __call__(self, obs, action):
        x = jnp.concatenate([obs, action], axis=-1)
        return MLP(self.hidden, 1, self.layer_norm)(x)[..., 0]


class RenormActor(nn.Module):
    """mu(s) of CrossQ: the `Actor` on a batch-renormalised MLP (`train` picks statistics)."""

    hidden: Sequence[int]
    action_dim: int
    action_low: float = -1.0
    action_high: float = 1.0
    momentum: float = 0.01
    warmup_steps: int = 100_000

    @nn.compact
    def __call__(self, obs, train: bool = False):
        mlp = RenormMLP(self.hidden, self.action_dim, self.momentum, self.warmup_steps)
        scale = (self.action_high - self.action_low) / 2.0
        center = (self.action_high + self.action_low) / 2.0
        return center + scale * nn.tanh(mlp(obs, train))


class RenormCritic(nn.Module):
    """Q(s, a) of CrossQ: ([..., obs_dim], [..., action_dim]) -> [...] on a batch-
    renormalised MLP. In training, call it once on the stacked (s, a) and (s', a')
    batches, so both halves share the batch statistics (CrossQ's joint pass)."""

    hidden: Sequence[int]
    momentum: float = 0.01
    warmup_steps: int = 100_000

    @nn.compact
    def __call__(self, obs, action, train: bool = False):
        x = jnp.concatenate([obs, action], axis=-1)
        return RenormMLP(self.hidden, 1, self.momentum, self.warmup_steps)(x, train)[..., 0]
