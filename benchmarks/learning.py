"""Learning benchmark: an algorithm's default preset for N env steps, several seeds.

DDPG on MJX Hopper-v5 or DQN on ALE Breakout. The seeds train as lanes of one
`python -m jaxrl_hb.run --seeds N` (its metrics.jsonl streams as it goes, one record per
lane per chunk, with a greedy eval every `--eval-every` chunks). At the end (or whenever
rerun with --summarize, e.g. while it still runs) it prints the final greedy return per
seed and across seeds and writes benchmarks/results/learning_<algo>.json.

    python benchmarks/learning.py --algo ddpg --seeds 3 --total-steps 1000000
    python benchmarks/learning.py --algo dqn --seeds 2 --total-steps 400000 --eval-every 400
    python benchmarks/learning.py --algo dqn --seeds 2 --summarize
"""

import argparse
import json
import os
import platform
import subprocess
import sys

import numpy as np

ENV_OF = {"ddpg": "hopper", "dqn": "breakout"}
# Reference lines drawn on the learning curve: (label, return).
REFERENCE_LINES = {
    "ddpg": [],
    "dqn": [("random agent ~1.7", 1.7), ("paper ~2 (Fig. 3)", 2.0)],
}
ANCHORS = {
    "ddpg": "anchor: CleanRL JAX DDPG 1208 +- 659 at 1M steps",
    "dqn": "anchors: random agent ~1.7, the paper ~2 bricks per episode, "
    "CleanRL JAX DQN 377.8 at 10M steps",
}


def run_dir(algo: str) -> str:
    # DDPG's results predate the algo flag and keep their folder name.
    return os.path.join("benchmarks", "results", f"learning_{algo}", "sweep")


def summarize(algo, seeds, total_steps) -> dict:
    RUN_DIR = run_dir(algo)  # noqa: N806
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
            f"{summary['final_mean']:.1f} +- {summary['final_std']:.1f} ({ANCHORS[algo]})"
        )
    with open(os.path.join("benchmarks", "results", f"learning_{algo}.json"), "w") as f:
        json.dump(summary, f, indent=2)
    figure = plot_learning(algo, all_records, per_seed)
    print(f"learning curve -> {figure}")
    return summary


def plot_learning(algo: str, records: list[dict], per_seed: dict, window: int = 50) -> str:
    """Greedy-eval and training-return curves per seed, with the reference lines.

    The training curve is a running mean over the last `window` chunks that ended an
    episode (game score for Breakout, episode return for Hopper).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (greedy, training) = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    for lane, (seed, values) in enumerate(per_seed.items()):
        steps, returns = (
            zip(*values["eval_curve"], strict=True) if values["eval_curve"] else ((), ())
        )
        greedy.plot(steps, returns, "o-", label=f"seed {seed}")
        done = [
            r for r in records if r.get("lane", 0) == lane and r.get("episode_return") is not None
        ]
        scores = np.array([r["episode_return"] for r in done])
        if len(scores):
            kernel = np.ones(min(window, len(scores))) / min(window, len(scores))
            smooth = np.convolve(scores, kernel, mode="valid")
            training.plot(
                [r["env_step"] for r in done][len(scores) - len(smooth) :],
                smooth,
                label=f"seed {seed}",
            )
    for axis in (greedy, training):
        for (label, value), style in zip(REFERENCE_LINES[algo], ("--", ":"), strict=False):
            axis.axhline(value, color="grey", linestyle=style, label=label)
        axis.set_xlabel("agent steps" if algo == "dqn" else "env steps")
        axis.grid(alpha=0.3)
        axis.legend(fontsize=8)
    unit = "game score (5 lives, unclipped)" if algo == "dqn" else "episode return"
    greedy.set_ylabel(unit)
    greedy.set_title(
        "greedy evaluation (10 games, epsilon 0.01)" if algo == "dqn" else "greedy evaluation"
    )
    training.set_title(f"training, running mean of {window} chunks' episodes")
    fig.suptitle(f"{algo.upper()} on {ENV_OF[algo]}: learning curve")
    fig.tight_layout()
    path = os.path.join("benchmarks", "results", f"learning_{algo}.png")
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--algo", choices=sorted(ENV_OF), default="ddpg")
    parser.add_argument("--seeds", type=int, default=3, help="seeds 0..N-1, as vmapped lanes")
    parser.add_argument("--total-steps", type=int, default=1_000_000)
    parser.add_argument("--eval-every", type=int, default=10)
    parser.add_argument("--summarize", action="store_true")
    args, extra = parser.parse_known_args()
    RUN_DIR = run_dir(args.algo)  # noqa: N806
    if not args.summarize:
        os.makedirs(os.path.dirname(RUN_DIR), exist_ok=True)
        cmd = [
            sys.executable,
            "-m",
            "jaxrl_hb.run",
            "--algo",
            args.algo,
            "--env",
            ENV_OF[args.algo],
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
    summarize(args.algo, list(range(args.seeds)), args.total_steps)


if __name__ == "__main__":
    main()
