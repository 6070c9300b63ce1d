"""Every host callback of jaxrl_hb lives here: the bridge from a jitted loop to a host env.

`make_host_step(host_env)` returns `host_step(actions) -> HostStep of jax arrays`, callable
inside `jit` and `lax.scan`. It is an *ordered* `io_callback`: JAX may drop, repeat or
reorder a `pure_callback`, but ordered io_callbacks run exactly once each, in program
order, which is what stepping a stateful emulator needs. An ordered io_callback cannot
be vmapped, so the loop calls it once per vector step with all lanes' envs folded into
its batch (`[lanes * envs]`), outside any vmap.

Why io_callback rather than ALE's own XLA FFI (`AtariVectorEnv.xla()`): the FFI is faster
per env step (4,060 vs 2,270 agent steps/s measured here, BENCHMARKS.md), but a DQN
update costs ~10x an env step on CPU, so the bridge is a few percent of a training step;
the callback keeps game score, life and reset bookkeeping in plain numpy, works with any
host env (the counting fake in tests included) and needs no NEXT_STEP-specific handle threading.
`benchmarks/breakout_bridge.py` measures both.
"""

import jax
import jax.numpy as jnp
import numpy as np
from jax.experimental import io_callback

from jaxrl_hb.envs.base import HostEnv, HostStep, host_step_shapes


def make_host_step(host_env: HostEnv):
    """host_step(actions int32 [num_envs]) -> HostStep of device arrays, in program order;
    the shapes are those `host_env` declares (`HostEnv.obs_shape`, `obs_dtype`)."""
    shapes = host_step_shapes(host_env)

    def call_host(actions):
        out = host_env.step(np.asarray(actions))
        return HostStep(*(np.asarray(x, s.dtype) for x, s in zip(out, shapes, strict=True)))

    def host_step(actions: jax.Array) -> HostStep:
        return io_callback(call_host, shapes, actions.astype(jnp.int32), ordered=True)

    return host_step
