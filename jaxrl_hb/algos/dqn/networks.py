"""DQN's Q-networks: the Nature CNN on uint8 frame stacks and an MLP for probe MDPs."""

import functools
from collections.abc import Callable, Sequence
from typing import Any

import flax.linen as nn
import jax.numpy as jnp

from jaxrl_hb.core.networks import MLP, lecun_normal_1d

# The plain head's hidden units (Mnih et al. 2015).
PLAIN_HEAD_WIDTH = 512


class NatureQNetwork(nn.Module):
    """The paper's (and Mnih et al. 2015's) DQN: 3 conv + 2 dense layers.

    uint8 stacks [..., 4, 84, 84] -> Q-values [..., num_actions] (float32). Frames are
    scaled to [0, 1] here so replay and the host bridge can stay uint8. `dtype` is the
    compute dtype of every layer (bfloat16: mixed precision); parameters stay float32.
    """

    num_actions: int
    conv_kernel_init: Callable = lecun_normal_1d  # flax's lecun_normal, compiled faster
    dueling: bool = False  # Wang et al. 2016's value and advantage streams (DuelingHead)
    # Units of the head's hidden layer, per dueling stream or of the plain head; 0: the
    # head's own (DuelingHead.hidden, PLAIN_HEAD_WIDTH). The 3136 x width layers hold
    # most of the weights, so their Adam passes cost more than their share of FLOPs.
    head_width: int = 0
    dtype: Any = jnp.float32

    @nn.compact
    def __call__(self, obs):
        x = jnp.moveaxis(obs.astype(self.dtype) / 255.0, -3, -1)  # NCHW -> NHWC
        conv = functools.partial(
            nn.Conv, padding="VALID", kernel_init=self.conv_kernel_init, dtype=self.dtype
        )
        x = nn.relu(conv(32, (8, 8), strides=(4, 4))(x))
        x = nn.relu(conv(64, (4, 4), strides=(2, 2))(x))
        x = nn.relu(conv(64, (3, 3), strides=(1, 1))(x))
        x = x.reshape(x.shape[:-3] + (-1,))
        if self.dueling:
            width = self.head_width or DuelingHead.hidden
            return DuelingHead(self.num_actions, width, self.dtype)(x).astype(jnp.float32)
        x = nn.relu(nn.Dense(self.head_width or PLAIN_HEAD_WIDTH, dtype=self.dtype)(x))
        return nn.Dense(self.num_actions, dtype=self.dtype)(x).astype(jnp.float32)


class DuelingHead(nn.Module):
    """Q = V + A - mean_a A from two streams: features [..., F] -> [..., A].

    The value stream learns from every action's target, which speeds up learning where
    most actions are worth about the same (most of Breakout's frames). 256 units per
    stream (Data-Efficient Rainbow's width) keep the plain head's 512 in total: a whole
    update then costs what the plain one does, where two 512-unit streams cost 1.4x
    (BENCHMARKS.md).
    """

    num_actions: int
    hidden: int = 256
    dtype: Any = jnp.float32

    def setup(self):
        self.value = nn.Dense(self.hidden, dtype=self.dtype)
        self.value_out = nn.Dense(1, dtype=self.dtype)
        self.advantage = nn.Dense(self.hidden, dtype=self.dtype)
        self.advantage_out = nn.Dense(self.num_actions, dtype=self.dtype)

    def streams(self, features):
        """(value [..., 1], advantage [..., A]) before they are combined."""
        value = self.value_out(nn.relu(self.value(features)))
        return value, self.advantage_out(nn.relu(self.advantage(features)))

    def __call__(self, features):
        value, advantage = self.streams(features)
        return value + advantage - jnp.mean(advantage, axis=-1, keepdims=True)


class MLPQNetwork(nn.Module):
    """Q-values from flat observations: [..., obs_dim] -> [..., num_actions] (probe MDPs)."""

    hidden: Sequence[int]
    num_actions: int
    dtype: Any = jnp.float32

    @nn.compact
    def __call__(self, obs):
        return MLP(self.hidden, self.num_actions, dtype=self.dtype)(obs.astype(jnp.float32))
