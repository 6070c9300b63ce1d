"""Compile time of the Nature CNN's `init`: flax's lecun_normal against `lecun_normal_1d`.

XLA CPU compiles the truncated-normal sampler of a 4-D conv kernel slowly; the network
now draws its conv kernels as flat vectors (`jaxrl_hb.core.networks.lecun_normal_1d`, same
values). Each repeat builds a fresh jitted `init` of the whole network (1 and 4 lanes,
vmapped as the trainers do) and times lowering plus compiling; the two kernel inits are
interleaved and medians reported.

    python benchmarks/init_compile.py [--lanes 1,4] [--repeats 3]
"""

import os
import statistics
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import flax.linen as nn  # noqa: E402
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

from benchmarks.common import write_result  # noqa: E402
from jaxrl_hb.algos.dqn.networks import NatureQNetwork
from jaxrl_hb.core.errors import OneLineParser  # noqa: E402
from jaxrl_hb.core.networks import lecun_normal_1d  # noqa: E402

KERNEL_INITS = {
    "flax lecun_normal": nn.initializers.lecun_normal(),
    "lecun_normal_1d": lecun_normal_1d,
}


def compile_seconds(num_lanes: int, kernel_init) -> float:
    """Seconds to lower and compile a vmapped init of the network over `num_lanes` keys."""
    net = NatureQNetwork(4, conv_kernel_init=kernel_init)
    obs = jnp.zeros((1, 4, 84, 84), jnp.uint8)
    keys = jax.random.split(jax.random.key(0), num_lanes)
    start = time.perf_counter()
    jax.jit(jax.vmap(lambda k: net.init(k, obs))).lower(keys).compile()
    return time.perf_counter() - start


def main() -> None:
    parser = OneLineParser(description=__doc__.splitlines()[0])
    parser.add_argument("--lanes", default="1,4")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    results = {}
    for num_lanes in [int(n) for n in args.lanes.split(",")]:
        times = {name: [] for name in KERNEL_INITS}
        for _ in range(args.repeats):
            for name, init in KERNEL_INITS.items():
                times[name].append(compile_seconds(num_lanes, init))
        medians = {name: statistics.median(t) for name, t in times.items()}
        ratio = medians["flax lecun_normal"] / medians["lecun_normal_1d"]
        print(
            f"{num_lanes} lane(s): flax lecun_normal {medians['flax lecun_normal']:.2f} s, "
            f"lecun_normal_1d {medians['lecun_normal_1d']:.2f} s -> {ratio:.2f}x faster compile"
        )
        results[str(num_lanes)] = {"seconds": times, "median_s": medians, "speedup": ratio}
    print("wrote", write_result("init_compile", {"lanes": results}))


if __name__ == "__main__":
    main()
