"""DQN (double, Nature CNN) on ALE Breakout (or the pixel probe env) via the host bridge:
the registry entry."""

from jaxrl_hb.algos.base import algorithm_from
from jaxrl_hb.algos.dqn import config, recipe

ALGORITHM = algorithm_from("dqn", ("breakout", "pixel-probe"), config, recipe)
