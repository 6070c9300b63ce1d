"""Learning benchmark: DDPG (default preset) on MJX Hopper-v5 for N env steps, several seeds.

Each seed is a normal `python -m jaxrl_hb.run` run (its metrics.jsonl streams as it
goes, with a greedy eval every `--eval-every` chunks), launched side by side. At the end
(or whenever rerun with --summarize) it prints the mean and spread of the final greedy
return across seeds and writes benchmarks/results/learning_ddpg.json.

    python benchmarks/learning_ddpg.py --seeds 0 1 2 --total-steps 1000000
    python benchmarks/learning_ddpg.py --seeds 0 1 2 --summarize
"""

import argparse
import json
import os
import platform
import subprocess
import sys

import numpy as np

OUT_ROOT = os.path.join("benchmarks", "results", "learning_ddpg")


def run_dir(seed: int) -> str:
    return os.path.join(OUT_ROOT, f"seed{seed}")


def summarize(seeds, total_steps) -> dict:
    per_seed = {}
    for seed in seeds:
        path = os.path.join(run_dir(seed), "metrics.jsonl")
        if not os.path.exists(path):
            continue
        records = [json.loads(line) for line in open(path) if line.strip()]
        evals = [(r["env_step"], r["eval_return"]) for r in records if "eval_return" in r]
        final_path = os.path.join(run_dir(seed), "eval.json")
        final = json.load(open(final_path)) if os.path.exists(final_path) else None
        per_seed[seed] = {
            "env_steps_reached": records[-1]["env_step"] if records else 0,
            "wall_time_s": records[-1]["wall_time"] if records else 0,
            "final_greedy_return": final["return_mean"] if final else None,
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
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--total-steps", type=int, default=1_000_000)
    parser.add_argument("--eval-every", type=int, default=10)
    parser.add_argument("--summarize", action="store_true")
    args, extra = parser.parse_known_args()
    if not args.summarize:
        procs = []
        for seed in args.seeds:
            cmd = [
                sys.executable,
                "-m",
                "jaxrl_hb.run",
                "--algo",
                "ddpg",
                "--env",
                "hopper",
                "--seed",
                str(seed),
                "--total-steps",
                str(args.total_steps),
                "--eval-every",
                str(args.eval_every),
                "--out",
                run_dir(seed),
                *extra,
            ]
            log = open(run_dir(seed) + ".log", "w")
            procs.append(subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT))
        for p in procs:
            p.wait()
    summarize(args.seeds, args.total_steps)


if __name__ == "__main__":
    main()
