"""jaxrl_hb: DQN on Breakout and DDPG on Hopper, as pure-functional JAX programs."""

__version__ = "0.1.0"
