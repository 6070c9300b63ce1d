"""Test setup: JAX on CPU, warnings from optional GPU back ends kept quiet, and one
persistent compilation cache for the whole session.

Many tests run the CLI in subprocesses with the same tiny config; the cache lets the
second and later processes load the compiled chunk instead of compiling it again
(programs with host callbacks, i.e. DQN's, are never cached, which JAX handles itself).
"""

import os
import tempfile

os.environ.setdefault("JAX_PLATFORMS", "cpu")
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault(
    "JAX_COMPILATION_CACHE_DIR", tempfile.mkdtemp(prefix="jaxrl_hb-test-jit-cache-")
)
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "1")
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES", "0")
