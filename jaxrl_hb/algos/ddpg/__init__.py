"""DDPG (and TD3's fixes) on MJX Hopper: the registry entry `ALGORITHM`."""

from jaxrl_hb.algos.base import Algorithm
from jaxrl_hb.algos.ddpg import config, recipe
from jaxrl_hb.algos.ddpg.agent import DDPGHParams

ALGORITHM = Algorithm(
    name="ddpg",
    env="hopper",
    settings=config.DDPGSettings,
    hparams=DDPGHParams,
    presets=config.PRESETS,
    validate=config.validate,
    env_steps_per_chunk=config.env_steps_per_chunk,
    build_agent=recipe.build_agent,
    build_runtime=recipe.build_runtime,
    build_policy=recipe.build_policy,
    replay_nbytes=recipe.replay_nbytes,
    env_nbytes=recipe.env_nbytes,
    memory_settings=recipe.memory_settings,
)
