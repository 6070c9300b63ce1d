"""DDPG's networks: a deterministic tanh actor and a critic Q(s, a), as plain MLPs,
CrossQ's batch-renormalised MLPs or SimbaV2-style hyperspherical encoders."""

from collections.abc import Sequence

import flax.linen as nn
import jax.numpy as jnp

from jaxrl_hb.core.hyperspherical import HyperEncoder, RunningNorm, RunningRMS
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


# A hyperspherical critic's head outputs Q in units of this many root-mean-square
# rewards: the return of a discount of 0.99, so Hopper's values (~300) are head outputs
# near 1, reached from unit-norm features without large weights. Only a scale: SimbaV2
# instead scales rewards by the running return's std and predicts a distribution.
VALUE_HORIZON = 100.0


class HyperActor(nn.Module):
    """mu(s) on SimbaV2-style layers: running-normalised obs, `HyperEncoder`, a Dense
    head and tanh into the action box. [..., obs_dim] -> [..., action_dim]."""

    hidden: Sequence[int]
    action_dim: int
    action_low: float = -1.0
    action_high: float = 1.0

    @nn.compact
    def __call__(self, obs, train: bool = False):
        x = HyperEncoder(self.hidden)(RunningNorm()(obs, train))
        scale = (self.action_high - self.action_low) / 2.0
        center = (self.action_high + self.action_low) / 2.0
        return center + scale * nn.tanh(nn.Dense(self.action_dim)(x))


class HyperCritic(nn.Module):
    """Q(s, a) on SimbaV2-style layers: ([..., obs_dim], [..., action_dim]) -> [...].

    The obs are normalised by running statistics and joined to the action; a Dense head
    on the `HyperEncoder` features gives Q / (VALUE_HORIZON * running RMS of rewards).
    In training pass `reward` [batch] (the batch's), which moves that RMS.
    """

    hidden: Sequence[int]

    @nn.compact
    def __call__(self, obs, action, reward=None, train: bool = False):
        x = jnp.concatenate([RunningNorm()(obs, train), action], axis=-1)
        head = nn.Dense(1)(HyperEncoder(self.hidden)(x))[..., 0]
        rms = RunningRMS()(
            jnp.zeros(()) if reward is None else reward, train and reward is not None
        )
        return VALUE_HORIZON * rms * head
