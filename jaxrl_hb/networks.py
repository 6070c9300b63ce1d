"""Flax building blocks the algorithms' networks share: an MLP and a faster-compiling
lecun_normal kernel init."""

import math
from collections.abc import Sequence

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
