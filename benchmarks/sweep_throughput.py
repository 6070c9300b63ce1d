"""Sweep benchmark: one process training N lanes against N sequential single runs.

Each measurement is a real `python -m jaxrl_hb.run` in a fresh process, so wall-clock
includes start-up and compilation, as a user pays it. Reported for each side:
  wall      the process's whole wall-clock (import, compile, train, final eval)
  train     seconds between the end of the first chunk and the end of the last
            (steady-state training; the first chunk holds the compile)
  peak RSS  the process's maximum resident memory
The sequential side is measured as one single run (lane 0's values) x N, and said so:
every lane does the same work, and N runs in a row would take hours here. Medians of
`--repeats` runs; results stream to benchmarks/results/sweep_throughput.json.

    python benchmarks/sweep_throughput.py                       # Hopper 24 lanes, Breakout 3
    python benchmarks/sweep_throughput.py --only hopper_batch32 breakout --repeats 1
"""

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

from jaxrl_hb.core.errors import OneLineParser

from common import hardware, write_result

# Checkpoints every 1M env steps: only at the end of these short runs.
# Per-lane budget: 3 chunks of 1,024 env steps (16 envs), learning from the second, so
# every lane does 2,048 updates of the default 2x256 actor and twin critics.
HOPPER = [
    "--algo", "ddpg", "--env", "hopper", "--periods-per-chunk", "64", "--total-steps", "3072",
    "--learning-starts", "1024", "--eval-episodes", "2", "--checkpoint-every", "1000000",
]  # fmt: skip
HOPPER_SWEEP = ["--seeds", "8", "--gamma", "0.99,0.9,0.8"]  # 24 lanes
# Breakout: 4 envs per lane, 8 periods of 4 agent steps per chunk; learning from step
# 1,024, so each lane does 256 CNN updates in its last 1,024 steps.
BREAKOUT = [
    "--algo", "dqn", "--preset", "nature", "--env", "breakout", "--total-steps", "2048",
    "--learning-starts", "1024",
    "--memory-size", "20000", "--eval-episodes", "1", "--eval-max-steps", "200",
    "--checkpoint-every", "1000000",
]  # fmt: skip
BREAKOUT_SWEEP = ["--seeds", "3"]

# Runs a command and prints its children's peak RSS (KiB) on the last stdout line.
RSS_WRAPPER = (
    "import resource, subprocess, sys; "
    "code = subprocess.run(sys.argv[1:]).returncode; "
    "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss); sys.exit(code)"
)


def measure(args: list[str]) -> dict:
    """One fresh `jaxrl_hb.run` process: wall, steady train seconds, peak RSS."""
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "run")
        cmd = [sys.executable, "-m", "jaxrl_hb.run", *args, "--out", out]
        start = time.perf_counter()
        proc = subprocess.run(
            [sys.executable, "-c", RSS_WRAPPER, *cmd], capture_output=True, text=True
        )
        wall = time.perf_counter() - start
        if proc.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd)} failed:\n{proc.stderr[-2000:]}")
        records = [json.loads(line) for line in open(os.path.join(out, "metrics.jsonl"))]
    times = sorted({r["wall_time"] for r in records})
    return {
        "wall_s": round(wall, 2),
        "train_s": round(times[-1] - times[0], 2),
        "peak_rss_gib": round(int(proc.stdout.split()[-1]) / 2**20, 3),
    }


def median_of(runs: list[dict], key: str) -> float:
    return statistics.median(r[key] for r in runs)


def compare(name, base, sweep, lanes: int, repeats: int, save=lambda partial: None) -> dict:
    """The sweep in one process against one single run x lanes, medians of `repeats`.

    save(partial) is called after every measurement, so a stopped benchmark keeps them.
    """
    sweep_runs, single_runs = [], []
    for _ in range(repeats):  # interleaved, so machine noise hits both sides alike
        sweep_runs.append(measure(base + sweep))
        save({"lanes": lanes, "sweep_runs": sweep_runs, "single_runs": single_runs})
        single_runs.append(measure(base))
        save({"lanes": lanes, "sweep_runs": sweep_runs, "single_runs": single_runs})
        print(f"  {name}: sweep {sweep_runs[-1]} | single {single_runs[-1]}", flush=True)
    result = {
        "lanes": lanes,
        "sweep_runs": sweep_runs,
        "single_runs": single_runs,
        "sweep_wall_s": median_of(sweep_runs, "wall_s"),
        "sequential_wall_s": lanes * median_of(single_runs, "wall_s"),
        "sweep_train_s": median_of(sweep_runs, "train_s"),
        "sequential_train_s": lanes * median_of(single_runs, "train_s"),
        "sweep_peak_rss_gib": max(r["peak_rss_gib"] for r in sweep_runs),
        "single_peak_rss_gib": max(r["peak_rss_gib"] for r in single_runs),
    }
    result["speedup_wall"] = round(result["sequential_wall_s"] / result["sweep_wall_s"], 2)
    result["speedup_train"] = round(result["sequential_train_s"] / result["sweep_train_s"], 2)
    print(
        f"{name}: {lanes} lanes in one process {result['sweep_wall_s']:.0f} s wall "
        f"({result['sweep_train_s']:.0f} s training) vs {lanes} x single run "
        f"{result['sequential_wall_s']:.0f} s ({result['sequential_train_s']:.0f} s): "
        f"{result['speedup_wall']:.2f}x wall, {result['speedup_train']:.2f}x training; "
        f"peak RSS {result['sweep_peak_rss_gib']:.2f} vs {result['single_peak_rss_gib']:.2f} GiB",
        flush=True,
    )
    return result


def main() -> None:
    parser = OneLineParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--only", nargs="+", choices=["hopper_batch256", "hopper_batch32", "breakout"]
    )
    parser.add_argument("--repeats", type=int, default=2)
    args = parser.parse_args()
    results = {"command": " ".join(sys.argv), "hardware": hardware(), "cases": {}}
    cases = {
        "hopper_batch256": (HOPPER + ["--batch-size", "256"], HOPPER_SWEEP, 24),
        "hopper_batch32": (HOPPER + ["--batch-size", "32"], HOPPER_SWEEP, 24),
        "breakout": (BREAKOUT, BREAKOUT_SWEEP, 3),
    }
    path = os.path.join("benchmarks", "results", "sweep_throughput.json")
    if os.path.exists(path):  # cases measured by earlier invocations are kept
        results["cases"] = json.load(open(path)).get("cases", {})

    def save(name, data):
        results["cases"][name] = data
        write_result("sweep_throughput", results)

    for name, (base, sweep, lanes) in cases.items():
        if args.only and name not in args.only:
            continue
        partial = lambda data, name=name: save(name, {**data, "partial": True})  # noqa: E731
        save(name, compare(name, base, sweep, lanes, args.repeats, partial))


if __name__ == "__main__":
    main()
