"""jaxrl_hb: DQN on Breakout and DDPG on Hopper, as pure-functional JAX programs."""

__version__ = "0.1.0"

import os as _os

# MuJoCo picks its OpenGL backend when it is first imported; EGL renders headless on
# these machines (measured; README, "Evaluating a run"), so it is the default unless the
# user chose one.
_os.environ.setdefault("MUJOCO_GL", "egl")
