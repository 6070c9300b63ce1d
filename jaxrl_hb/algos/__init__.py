"""The algorithm registry: the only place that lists the algorithms.

Each entry is an `algos.base.Algorithm` from its own folder (agent, networks, config,
recipe). Adding an algorithm is one new folder and one line here.
"""

from jaxrl_hb.algos import ddpg, dqn
from jaxrl_hb.algos.base import Algorithm

ALGOS: dict[str, Algorithm] = {
    "ddpg": ddpg.ALGORITHM,
    "dqn": dqn.ALGORITHM,
}
