"""DDPG (and TD3's fixes, or CrossQ-style) on MJX Hopper (or the continuous probe env):
the registry entry."""

from jaxrl_hb.algos.base import algorithm_from
from jaxrl_hb.algos.ddpg import config, recipe

ALGORITHM = algorithm_from("ddpg", ("hopper", "probe"), config, recipe)
