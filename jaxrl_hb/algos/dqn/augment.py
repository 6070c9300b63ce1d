"""DrQ's image augmentation for DQN: random shifts of whole frame stacks, inside the jitted
update (Kostrikov et al. 2020; Yarats et al. 2021 use it with DQN as DrQ(epsilon))."""

import chex
import jax
import jax.numpy as jnp

# Pixels of edge padding before the 84x84 crop: shifts of up to +-4 in each direction.
SHIFT_PAD = 4


def random_shift(key: chex.PRNGKey, stacks: chex.Array, pad: int = SHIFT_PAD) -> chex.Array:
    """uint8 stacks [batch, frames, H, W] -> the same shape, each stack moved by its own
    (dy, dx) in [-pad, pad]^2: edge-padded by `pad`, then cropped back to H x W.

    All frames of a stack share one shift (the stack stays one consistent picture).
    """
    batch, frames, height, width = stacks.shape
    padded = jnp.pad(stacks, ((0, 0), (0, 0), (pad, pad), (pad, pad)), mode="edge")
    corners = jax.random.randint(key, (batch, 2), 0, 2 * pad + 1)

    def crop(image, corner):
        return jax.lax.dynamic_slice(image, (0, corner[0], corner[1]), (frames, height, width))

    return jax.vmap(crop)(padded, corners)
