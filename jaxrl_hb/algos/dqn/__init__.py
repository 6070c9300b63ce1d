"""DQN (double, Nature CNN) on ALE Breakout via the host bridge: the registry entry."""

from jaxrl_hb.algos.base import Algorithm
from jaxrl_hb.algos.dqn import config, recipe
from jaxrl_hb.algos.dqn.agent import DQNHParams

ALGORITHM = Algorithm(
    name="dqn",
    env="breakout",
    settings=config.DQNSettings,
    hparams=DQNHParams,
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
