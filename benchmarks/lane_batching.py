"""DQN sweeps on Breakout: lanes as one vmap against lanes unrolled (`--lane-batching`).

A vmap over lanes batches every lane's CNN kernels, and XLA lowers that convolution to
a grouped convolution; XLA CPU runs those far slower than the same lanes as separate
convolutions. Both sides run the real training runtime (ALE envs through the host
callback, replay, updates at train frequency 4), `--seeds N` lanes of the default preset,
timed after the learning chunk is compiled; repeats interleaved, medians reported.

    python benchmarks/lane_batching.py [--lanes 2,6] [--repeats 3] [--chunks 3]
"""

import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import numpy as np  # noqa: E402

from benchmarks.common import write_result  # noqa: E402
from benchmarks.dqn_throughput import WARM_STEPS, ours_rate  # noqa: E402
from jaxrl_hb.core.errors import OneLineParser  # noqa: E402
from jaxrl_hb.launch.config import from_preset, lanes, validate  # noqa: E402


def main():
    parser = OneLineParser()
    parser.add_argument("--lanes", default="2,6", help="lane counts, comma separated")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--chunks", type=int, default=3, help="chunks per timed repeat")
    parser.add_argument("--name", default="lane_batching", help="results/<name>.json")
    args = parser.parse_args()

    measures, closers, compile_s = {}, [], {}
    for count in (int(n) for n in args.lanes.split(",")):
        for batching in ("vmap", "unroll"):
            config = validate(
                from_preset(
                    "nature",
                    algo="dqn",
                    seeds=count,
                    memory_size=20_000,
                    learning_starts=WARM_STEPS,
                    lane_batching=batching,
                )
            )
            name = f"{count} lanes, {batching}"
            start = time.perf_counter()
            measure, close = ours_rate(config, args.chunks, lanes(config))
            compile_s[name] = time.perf_counter() - start
            measures[name] = (measure, count)
            closers.append(close)
            print(f"built {name} in {compile_s[name]:.0f}s (warm-up and compiles)", flush=True)

    rates = {name: [] for name in measures}
    for repeat in range(args.repeats):
        for name, (measure, count) in measures.items():
            rates[name].append(count * measure())  # agent steps/s summed over lanes
            print(f"repeat {repeat}: {name}: {rates[name][-1]:.1f} agent steps/s", flush=True)
    medians = {name: float(np.median(r)) for name, r in rates.items()}
    print(f"\n{'case':20s} {'agent steps/s (all lanes)':>26s} {'unroll / vmap':>14s}")
    for name, rate in medians.items():
        vmapped = medians[name.replace("unroll", "vmap")]
        print(f"{name:20s} {rate:26.1f} {rate / vmapped:13.2f}x")
    for close in closers:
        close()
    write_result(
        args.name,
        {
            "build_seconds": compile_s,
            "rates": rates,
            "medians": medians,
        },
    )


if __name__ == "__main__":
    main()
