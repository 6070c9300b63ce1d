"""Lanes across devices: a 1-D mesh whose one axis, "lanes", splits every [lanes] leaf.

Lanes never talk to each other, so sharding the leading axis of the state, hparams and
keys makes each device run its own lanes with no communication; XLA partitions the
vmapped program by itself. Used for the MJX (DDPG) loop. The Breakout loop stays on one
device: its ordered host callback (one ALE call for all lanes) cannot be partitioned.
"""

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

LANE_AXIS = "lanes"


def lane_device_count(num_lanes: int, num_devices: int) -> int:
    """The most devices (<= num_devices) that split num_lanes evenly."""
    return max(d for d in range(1, num_devices + 1) if num_lanes % d == 0)


def lane_sharding(num_lanes: int, devices=None) -> NamedSharding:
    """Sharding of [lanes, ...] arrays over as many of `devices` (default: all) as divide
    the lane count; the other axes are replicated."""
    devices = list(jax.devices() if devices is None else devices)
    used = devices[: lane_device_count(num_lanes, len(devices))]
    return NamedSharding(Mesh(np.array(used), (LANE_AXIS,)), PartitionSpec(LANE_AXIS))


def describe(sharding: NamedSharding) -> str:
    count = sharding.mesh.size
    return f"lanes on {count} {sharding.mesh.devices.flat[0].platform} device" + (
        "s" if count > 1 else ""
    )
