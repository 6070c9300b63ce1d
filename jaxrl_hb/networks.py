"""Flax modules: MLP actor and critic for continuous control, Q-networks for DQN."""

import functools
import math
from collections.abc import Callable, Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp

# The truncation point of lecun_normal's truncated normal and its std on [-2, 2].
_TRUNCATION, _TRUNCATED_STD = 2.0, 0.87962566103423978


def lecun_normal_1d(key, shape, dtype=jnp.float32):
    """Flax's default kernel init (lecun_normal), drawn as one flat vector and reshaped.

    Same values up to float rounding (JAX draws random bits flat anyway). Why: XLA CPU
    compiles the truncated-normal sampler of a 4-D conv kernel about 4x slower than a
    1-D one (1.8 s against 0.4 s per kernel, measured), which made the Nature CNN's
    `init` the slowest compile of a short DQN run.
    """
    fan_in = math.prod(shape[:-1])  # [..., in, out]: kernel window x input features
    std = math.sqrt(1.0 / fan_in) / _TRUNCATED_STD
    flat = jax.random.truncated_normal(key, -_TRUNCATION, _TRUNCATION, (math.prod(shape),), dtype)
    return (flat * std).reshape(shape)


class MLP(nn.Module):
    """Dense layers with ReLU between them; optional LayerNorm before each ReLU."""

    hidden: Sequence[int]
    out_dim: int
    layer_norm: bool = False

    @nn.compact
    def __call__(self, x):
        for width in self.hidden:
            x = nn.Dense(width)(x)
            if self.layer_norm:
                x = nn.LayerNorm()(x)
            x = nn.relu(x)
        return nn.Dense(self.out_dim)(x)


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


class NatureQNetwork(nn.Module):
    """The paper's (and Mnih et al. 2015's) DQN: 3 conv + 2 dense layers.

    uint8 stacks [..., 4, 84, 84] -> Q-values [..., num_actions]. Frames are scaled to
    [0, 1] here so replay and the host bridge can stay uint8.
    """

    num_actions: int
    conv_kernel_init: Callable = lecun_normal_1d  # flax's lecun_normal, compiled faster

    @nn.compact
    def __call__(self, obs):
        x = jnp.moveaxis(obs.astype(jnp.float32) / 255.0, -3, -1)  # NCHW -> NHWC
        conv = functools.partial(nn.Conv, padding="VALID", kernel_init=self.conv_kernel_init)
        x = nn.relu(conv(32, (8, 8), strides=(4, 4))(x))
        x = nn.relu(conv(64, (4, 4), strides=(2, 2))(x))
        x = nn.relu(conv(64, (3, 3), strides=(1, 1))(x))
        x = x.reshape(x.shape[:-3] + (-1,))
        x = nn.relu(nn.Dense(512)(x))
        return nn.Dense(self.num_actions)(x)


class MLPQNetwork(nn.Module):
    """Q-values from flat observations: [..., obs_dim] -> [..., num_actions] (probe MDPs)."""

    hidden: Sequence[int]
    num_actions: int

    @nn.compact
    def __call__(self, obs):
        return MLP(self.hidden, self.num_actions)(obs.astype(jnp.float32))
