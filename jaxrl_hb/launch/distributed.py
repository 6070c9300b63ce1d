"""Several hosts: the same command on every host with `--distributed`, one process each.

`start()` joins the processes with `jax.distributed.initialize()`: on SLURM, Open MPI or
Kubernetes it finds the coordinator, process count and rank itself; elsewhere set
JAX_COORDINATOR_ADDRESS=host:port, JAX_NUM_PROCESSES and JAX_PROCESS_ID. After that
`jax.devices()` lists every host's devices, so the lane mesh (`sharding.py`) spans them
and each host trains its share of the lanes. `Host` is what the run loop needs on top:
every process computes, process 0 alone writes files, and host-side decisions (what was
logged, whether to stop) are made on data all processes share.

Lanes split over the processes in even blocks, in process order (`check_lane_split`);
DQN's lane mesh (`envs/host_bridge.py`) puts block p on process p, so each process
steps its own lanes' ALE games on its own host.
"""

import os


def start() -> None:
    """Join the multi-process run (call before any other JAX use)."""
    import jax

    from jaxrl_hb.launch.config import ConfigError

    # CPU hosts exchange data through gloo: JAX's default today, pinned so that the
    # all-gathers work whatever a later version defaults to.
    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    counts = {}
    for name, var in (("num_processes", "JAX_NUM_PROCESSES"), ("process_id", "JAX_PROCESS_ID")):
        if var in os.environ:
            if not os.environ[var].isdigit():
                raise ConfigError(f"distributed: {var}={os.environ[var]!r} is not an integer")
            counts[name] = int(os.environ[var])
    try:
        jax.distributed.initialize(**counts)
    except ValueError as err:  # no cluster found: JAX names what it missed
        raise ConfigError(
            f"distributed: no other processes to join ({str(err).splitlines()[0]}); "
            "on a machine without SLURM, Open MPI or Kubernetes set "
            "JAX_COORDINATOR_ADDRESS=host:port, JAX_NUM_PROCESSES and JAX_PROCESS_ID"
        ) from None
    # Arrays made without a device (env constants, the MJX model) go to this host's own
    # device; the default would be global device 0, which only process 0 can address.
    jax.config.update("jax_default_device", jax.local_devices()[0])


def check_lane_split(num_lanes: int) -> None:
    """One-line ConfigError unless the lanes split evenly over the processes (a process
    without a whole block of lanes would have nothing, or part of a lane, to train)."""
    import jax

    from jaxrl_hb.launch.config import ConfigError

    count = jax.process_count()
    if num_lanes % count:
        raise ConfigError(
            f"distributed: {num_lanes} lanes do not split evenly over {count} processes "
            f"(give seeds x sweep values a multiple of {count})"
        )


# Barriers go through the coordinator's key-value store, whose timeout is ours to set;
# the gloo collectives behind `fetch` give up after 30 s of waiting for a peer, so every
# fetch is preceded by a barrier (hosts can drift by more than that, e.g. in compiles).
BARRIER_TIMEOUT_MS = 30 * 60 * 1000


class Host:
    """This process's part in the run. leader: process 0, the one that writes files."""

    def __init__(self, leader: bool, multi: bool):
        self.leader = leader
        self.multi = multi  # more than one process
        self._barriers = 0

    @classmethod
    def current(cls) -> "Host":
        import jax

        return cls(leader=jax.process_index() == 0, multi=jax.process_count() > 1)

    def fetch(self, tree):
        """The whole of a pytree of [lanes] arrays as numpy, on every process."""
        import jax
        import jax.numpy as jnp

        if not self.multi:
            return jax.device_get(tree)
        from jax.experimental import multihost_utils

        self.barrier("fetch")
        # Typed PRNG keys cannot be gathered as such: gather their data, then re-wrap.
        is_key = [jnp.issubdtype(x.dtype, jax.dtypes.prng_key) for x in jax.tree.leaves(tree)]
        impls = [
            jax.random.key_impl(x) if k else None for x, k in zip(jax.tree.leaves(tree), is_key)
        ]
        raw = jax.tree.map(
            lambda x: jax.random.key_data(x) if jnp.issubdtype(x.dtype, jax.dtypes.prng_key) else x,
            tree,
        )
        leaves, treedef = jax.tree.flatten(multihost_utils.process_allgather(raw, tiled=True))
        leaves = [
            jax.random.wrap_key_data(x, impl=impl) if impl is not None else x
            for x, impl in zip(leaves, impls)
        ]
        return jax.tree.unflatten(treedef, leaves)

    def agree(self, flag: bool) -> bool:
        """True on every process if `flag` is true on any (e.g. one host got SIGTERM)."""
        if not self.multi:
            return flag
        import numpy as np

        return bool(np.any(self.fetch(np.array([flag]))))

    def barrier(self, name: str) -> None:
        """Wait until every process gets here (e.g. the leader made the run directory)."""
        if not self.multi:
            return
        from jax._src import distributed as jax_distributed

        # Every process makes the same calls in the same order, so the count names them.
        self._barriers += 1
        jax_distributed.global_state.client.wait_at_barrier(
            f"jaxrl_hb/{self._barriers}/{name}", BARRIER_TIMEOUT_MS
        )
