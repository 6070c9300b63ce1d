"""SimbaV2-style hyperspherical layers (Lee et al. 2025, "Hyperspherical Normalization
for Scalable Deep Reinforcement Learning"): features and weights kept on the unit
sphere, so neither can grow during training and the effective learning rate stays put.

- `RunningNorm`: inputs standardised by running statistics (collection "batch_stats").
- `RunningRMS`: the running root mean square of a batch quantity (the critic's rewards).
- `HyperEmbedder`: a constant appended, projected onto the sphere, then a unit-norm
  linear map, a learnt per-unit scale and back onto the sphere.
- `HyperBlock`: an MLP (4x wide, ReLU) whose output is put on the sphere and mixed into
  the residual stream by a learnt interpolation (LERP), then normalised again.
- `HyperEncoder`: the embedder and `len(hidden)` blocks, all `hidden[0]` wide.
- `project_hyper_kernels`: after every optimizer step, each `HyperDense` kernel's
  columns back to unit norm (the paper's weight projection).

The scalers' (start, scale) split is the paper's (init, scale): the parameter starts
at `scale` and is multiplied by start/scale, so its Adam steps are of the size of the unit weights'.
Init values follow the paper's defaults: scalers sqrt(2/width), the LERP rate
1/(blocks+1) with scale 1/sqrt(width), the appended constant 3.
"""

import math
from collections.abc import Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp

EPS = 1e-8
C_SHIFT = 3.0  # the constant appended before the first projection (the paper's c_shift)
EXPANSION = 4  # a block's inner width over its stream width


def l2_normalise(x, axis: int = -1):
    """x / ||x|| along `axis` (||x|| floored at 1e-8)."""
    # A sum of squares, not jnp.linalg.norm: under jax 0.10.2 on CPU, the loop's compiled
    # chunk with norm's reduction in it stalled without finishing (jax 0.12.1 ran it).
    square = jnp.sum(jnp.square(x), axis=axis, keepdims=True)
    return x * jax.lax.rsqrt(jnp.maximum(square, EPS * EPS))


def unit_columns(key, shape, dtype=jnp.float32):
    """A kernel [in, out] of orthogonal init with unit-norm columns (one per output unit)."""
    return l2_normalise(nn.initializers.orthogonal()(key, shape, dtype), axis=0)


class HyperDense(nn.Module):
    """x @ W without bias; W [in, features] has unit-norm columns (kept so by
    `project_hyper_kernels` after each optimizer step)."""

    features: int

    @nn.compact
    def __call__(self, x):
        kernel = self.param("kernel", unit_columns, (x.shape[-1], self.features))
        return x @ kernel


class Scaler(nn.Module):
    """x * s per feature: s = p * start / scale, the parameter p starting at `scale`,
    so s starts at `start` and Adam moves it by steps of about lr * start / scale."""

    start: float
    scale: float

    @nn.compact
    def __call__(self, x):
        p = self.param("scaler", nn.initializers.constant(self.scale), (x.shape[-1],))
        return x * p * (self.start / self.scale)


class RunningNorm(nn.Module):
    """(x - mean) / sqrt(var + 1e-8) with running statistics over every leading axis.

    In training (`train=True`) the statistics first move towards the batch's by
    max(1 / calls, momentum): the first call takes the batch's exactly, later ones an
    exponential average, so the start needs no warm-up. Both modes then normalise with
    the running statistics, so training and acting compute the same function; no
    gradient flows into them. x: [..., features].
    """

    momentum: float = 0.01

    @nn.compact
    def __call__(self, x, train: bool = False):
        features = x.shape[-1]
        mean = self.variable("batch_stats", "mean", jnp.zeros, (features,))
        var = self.variable("batch_stats", "var", jnp.ones, (features,))
        calls = self.variable("batch_stats", "calls", jnp.zeros, (), jnp.int32)
        if train and not self.is_initializing():
            axes = tuple(range(x.ndim - 1))
            batch_mean, batch_var = jax.lax.stop_gradient((jnp.mean(x, axes), jnp.var(x, axes)))
            rate = jnp.maximum(1.0 / (calls.value + 1), self.momentum)
            # The variance about the new mean: the old spread, the batch's and the shift.
            new_mean = mean.value + rate * (batch_mean - mean.value)
            var.value = (1 - rate) * (var.value + rate * jnp.square(batch_mean - mean.value)) + (
                rate * batch_var
            )
            mean.value = new_mean
            calls.value = calls.value + 1
        return (x - mean.value) / jnp.sqrt(var.value + EPS)


class RunningRMS(nn.Module):
    """sqrt(running mean of x^2) over every axis of x, a scalar (floored at 1e-8),
    moved in training as `RunningNorm`'s statistics are; no gradient flows into it."""

    momentum: float = 0.01

    @nn.compact
    def __call__(self, x, train: bool = False):
        square = self.variable("batch_stats", "mean_square", jnp.ones, ())
        calls = self.variable("batch_stats", "calls", jnp.zeros, (), jnp.int32)
        if train and not self.is_initializing():
            rate = jnp.maximum(1.0 / (calls.value + 1), self.momentum)
            batch = jax.lax.stop_gradient(jnp.mean(jnp.square(x)))
            square.value = square.value + rate * (batch - square.value)
            calls.value = calls.value + 1
        return jnp.sqrt(jnp.maximum(square.value, EPS))


class HyperEmbedder(nn.Module):
    """[..., in] -> [..., width] on the unit sphere."""

    width: int

    @nn.compact
    def __call__(self, x):
        shift = jnp.full(x.shape[:-1] + (1,), C_SHIFT, x.dtype)
        x = l2_normalise(jnp.concatenate([x, shift], axis=-1))
        scale = math.sqrt(2.0 / self.width)
        return l2_normalise(Scaler(scale, scale)(HyperDense(self.width)(x)))


class HyperBlock(nn.Module):
    """One residual block on the sphere: [..., width] -> [..., width], unit norm.

    num_blocks sets the LERP rate's init, 1 / (num_blocks + 1)."""

    num_blocks: int

    @nn.compact
    def __call__(self, x):
        width = x.shape[-1]
        inner = EXPANSION * width
        scale = math.sqrt(2.0 / inner)
        y = nn.relu(Scaler(scale, scale)(HyperDense(inner)(x)))
        y = l2_normalise(HyperDense(width)(y))
        alpha = Scaler(1.0 / (self.num_blocks + 1), 1.0 / math.sqrt(width))
        return l2_normalise(x + alpha(y - x))


class HyperEncoder(nn.Module):
    """The embedder to hidden[0] and len(hidden) blocks: [..., in] -> [..., hidden[0]],
    unit norm. Every width in `hidden` must be the same (the residual stream's)."""

    hidden: Sequence[int]

    @nn.compact
    def __call__(self, x):
        x = HyperEmbedder(self.hidden[0])(x)
        for _ in self.hidden:
            x = HyperBlock(len(self.hidden))(x)
        return x


def project_hyper_kernels(params: dict) -> dict:
    """`params` with every `HyperDense` kernel's columns scaled to unit norm; all else
    as it was. Leaves may carry leading ensemble axes: kernels [..., in, out]."""

    def walk(tree):
        out = {}
        for name, value in tree.items():
            if name.startswith("HyperDense"):
                out[name] = {**value, "kernel": l2_normalise(value["kernel"], axis=-2)}
            elif isinstance(value, dict):
                out[name] = walk(value)
            else:
                out[name] = value
        return out

    return walk(params)
