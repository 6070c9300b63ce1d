"""jaxrl_hb: DQN on Breakout and DDPG on Hopper, as pure-functional JAX programs.

    run = jaxrl_hb.train(algo="ddpg", env="hopper", total_steps=150_000)
    policy = jaxrl_hb.load_policy(run.run_dir)   # or an exported policy; run.policy too
    action = policy(obs)

The public names load lazily, so `jaxrl_hb.analysis` (numpy and matplotlib only) can be
imported where jax is not installed.
"""

__version__ = "0.2.0"

import os as _os

# MuJoCo picks its OpenGL backend when it is first imported; EGL renders headless on
# these machines (measured; README, "Evaluating a run"), so it is the default unless the
# user chose one.
_os.environ.setdefault("MUJOCO_GL", "egl")

# Public name -> the module that defines it.
_PUBLIC = {
    "train": "jaxrl_hb.launch.api",
    "Run": "jaxrl_hb.launch.api",
    "load_policy": "jaxrl_hb.launch.policy",
    "Policy": "jaxrl_hb.launch.policy",
    "PolicySpec": "jaxrl_hb.launch.policy",
    "ConfigError": "jaxrl_hb.core.errors",
}
__all__ = sorted(_PUBLIC)


def __getattr__(name):
    if name in _PUBLIC:
        import importlib

        return getattr(importlib.import_module(_PUBLIC[name]), name)
    raise AttributeError(f"module 'jaxrl_hb' has no attribute {name!r}")
