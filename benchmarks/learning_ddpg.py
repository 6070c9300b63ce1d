"""Learning benchmark: DDPG (default preset) on MJX Hopper-v5 for N env steps, several seeds.

The seeds train as lanes of one vmapped `python -m jaxrl_hb.run --seeds N` (its
metrics.jsonl streams as it goes, one record per lane per chunk, with a greedy eval every
`--eval-every` chunks). At the end (or whenever rerun with --summarize) it prints the
mean and spread of the final greedy return across seeds and writes
benchmarks/results/learning_ddpg.json.

    python benchmarks/learning_ddpg.py --seeds 3 --total-steps 1000000
    python benchmarks/learning_ddpg.py --seeds 3 --summarize
"""

import argparse
import json
import os
import platform
import subprocess
import sys

import numpy as np

OUT_ROOT = os.path.join("benchmarks", "results", "learning_ddpg")


RUN_DIR = os.path.join(OUT_ROOT, "sweep")


def summarize(seeds, total_steps) -> dict:
    path = os.path.join(RUN_DIR, "metrics.jsonl")
    all_records = [json.loads(line) for line in open(path) if line.strip()]
    final_path = os.path.join(RUN_DIR, "eval.json")
    finals = json.load(open(final_path))["lanes"] if os.path.exists(final_path) else None
    per_seed = {}
    for lane, seed in enumerate(seeds):
        records = [r for r in all_records if r.get("lane", 0) == lane]
        if not records:
            continue
        evals = [(r["env_step"], r["eval_return"]) for r in records if "eval_return" in r]
        per_seed[seed] = {
            "env_steps_reached": records[-1]["env_step"],
            "wall_time_s": records[-1]["wall_time"],
            "final_greedy_return": finals[lane]["return_mean"] if finals else None,
            "last_periodic_eval": evals[-1] if evals else None,
            "eval_curve": evals,
        }
    finals = [
        v["final_greedy_return"] for v in per_seed.values() if v["final_greedy_return"] is not None
    ]
    summary = {
        "command": " ".join(sys.argv),
        "total_steps": total_steps,
        "hardware": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores",
        "per_seed": per_seed,
        "final_mean": float(np.mean(finals)) if finals else None,
        "final_std": float(np.std(finals)) if finals else None,
    }
    for seed, v in per_seed.items():
        print(
            f"seed {seed}: reached {v['env_steps_reached']:,} steps in "
            f"{v['wall_time_s'] / 60:.0f} min; final greedy {v['final_greedy_return']}; "
            f"last periodic eval {v['last_periodic_eval']}"
        )
    if finals:
        print(
            f"final greedy return over {len(finals)} seeds: "
            f"{summary['final_mean']:.0f} +- {summary['final_std']:.0f} "
            "(anchor: CleanRL JAX DDPG 1208 +- 659 at 1M steps)"
        )
    with open(os.path.join("benchmarks", "results", "learning_ddpg.json"), "w") as f:
        json.dump(summary, f, indent=2)
    return summary


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--seeds", type=int, default=3, help="seeds 0..N-1, as vmapped lanes")
    parser.add_argument("--total-steps", type=int, default=1_000_000)
    parser.add_argument("--eval-every", type=int, default=10)
    parser.add_argument("--summarize", action="store_true")
    args, extra = parser.parse_known_args()
    if not args.summarize:
        os.makedirs(OUT_ROOT, exist_ok=True)
        cmd = [
            sys.executable,
            "-m",
            "jaxrl_hb.run",
            "--algo",
            "ddpg",
            "--env",
            "hopper",
            "--seeds",
            str(args.seeds),
            "--total-steps",
            str(args.total_steps),
            "--eval-every",
            str(args.eval_every),
            "--out",
            RUN_DIR,
            *extra,
        ]
        with open(RUN_DIR + ".log", "w") as log:
            subprocess.run(cmd, stdout=log, stderr=subprocess.STDOUT, check=False)
    summarize(list(range(args.seeds)), args.total_steps)


if __name__ == "__main__":
    main()
