"""Test setup: JAX on CPU, warnings from optional GPU back ends kept quiet."""

import os

os.environ.setdefault("JAX_PLATFORMS", "cpu")
os.environ.setdefault("MUJOCO_GL", "egl")
