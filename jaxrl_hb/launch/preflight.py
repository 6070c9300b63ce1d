"""Memory preflight: what a run's state will take, by part, checked before anything is
allocated. The algorithm's registry entry gives the replay and env sizes and the flags
behind each part; the agent's size comes from `jax.eval_shape` of its `init`.
"""

import os

import jax

from jaxrl_hb.algos import ALGOS
from jaxrl_hb.core.trees import tree_nbytes
from jaxrl_hb.launch.config import ConfigError, RunConfig, allocation, to_hparams

MEMORY_FRACTION = 0.8  # of the memory that holds the run's state (RAM on CPU)


def agent_nbytes(config: RunConfig) -> int:
    """One lane's agent state (params, target params, optimizer state), from shapes only."""
    agent = ALGOS[config.algo].build_agent(config)
    # The key and the hyperparameters are built inside eval_shape too: made outside, each
    # would be an eager op, compiled and run before the check could refuse the run.
    return tree_nbytes(
        jax.eval_shape(lambda: agent.init(jax.random.key(config.seed), to_hparams(config)))
    )


def memory_estimate(config: RunConfig, num_lanes: int) -> dict[str, int]:
    """Bytes the run's state will take, by part (replay, agent, env), before allocating.

    XLA's temporaries (activations of one batch) are not counted: they are small next to
    these for the batch sizes used here.
    """
    algorithm = ALGOS[config.algo]
    return {
        "replay": algorithm.replay_nbytes(config) * num_lanes,
        "agent": agent_nbytes(config) * num_lanes,
        "env": algorithm.env_nbytes(config, num_lanes),
    }


def memory_limit() -> tuple[int, str]:
    """(bytes, what they are) that the run's state may take on the default device."""
    device = jax.devices()[0]
    stats = device.memory_stats() if device.platform != "cpu" else None
    if stats and "bytes_limit" in stats:
        return int(MEMORY_FRACTION * stats["bytes_limit"]), f"{device.device_kind} memory"
    total = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    return int(MEMORY_FRACTION * total), "this machine's RAM"


def check_memory(config: RunConfig, num_lanes: int) -> dict[str, int]:
    """Refuse a run whose replay, agent and env state cannot fit, before allocating any.

    Returns the estimate by part (bytes) for the start-of-run report.
    """
    shared = allocation(config)
    estimate = memory_estimate(shared, num_lanes)
    needed = sum(estimate.values())
    limit, where = memory_limit()
    if needed > limit:
        # Name the setting behind the largest part: that is the one to lower.
        culprit = ALGOS[config.algo].memory_settings(shared)[max(estimate, key=estimate.get)]
        lanes_text = f" for {num_lanes} lanes" if num_lanes > 1 else ""
        parts = ", ".join(f"{name} {size / 2**30:.2f}" for name, size in estimate.items())
        raise ConfigError(
            f"{culprit}: the run needs {needed / 2**30:.1f} GiB{lanes_text} ({parts} GiB), "
            f"more than {limit / 2**30:.1f} GiB ({MEMORY_FRACTION:.0%} of {where})"
        )
    return estimate
