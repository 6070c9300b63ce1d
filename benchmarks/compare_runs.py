"""Learning runs of different settings side by side, seeds pooled per setting.

Each positional argument is one group: a run directory, or several joined by commas
whose lanes are seeds of the same settings (e.g. two 2-seed runs of one preset). It
prints, per group, the mean of its seeds' periodic greedy evaluations at every step
all its runs share, then each seed's final evaluation (the run's eval.json, else its
last periodic one), the group's mean with a 95% t interval, and every group's
difference from the first with its 95% Welch interval. It writes the table to
benchmarks/results/<--name>.json and draws each group's mean and seeds, beside the
published anchors of the first run's env, in <--name>.png.

    cd benchmarks/results/learning_dqn && python ../../compare_runs.py \\
        default-100k,data-efficient batch16-100k --labels "batch 32" "batch 16" \\
        --name compare_dqn_batch16
"""

import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from benchmarks import common  # noqa: E402
from benchmarks.learning import draw_anchors, eval_curves, final_evaluation  # noqa: E402
from experiments.runner.verdict import difference, evidence_of  # noqa: E402
from jaxrl_hb.core.errors import EXIT_BAD_INPUT, ConfigError, OneLineParser  # noqa: E402
from jaxrl_hb.store.metrics import read_metrics  # noqa: E402


def seed_curves(run_dir: str) -> list[dict[int, float]]:
    """Per lane of the run, {env step: periodic greedy eval_return}."""
    records = read_metrics(os.path.join(run_dir, "metrics.jsonl"))
    return [dict(points) for points in eval_curves(records).values()]


def seed_finals(run_dir: str, curves: list[dict[int, float]]) -> list[tuple[float, int]]:
    """Per lane, (final evaluation, its env step): eval.json's return_mean where the run
    has one (a finished run), else the lane's last periodic evaluation."""
    final = final_evaluation(run_dir)
    if final is not None:
        return [(float(value), int(final["env_step"])) for value in final["per_seed"].values()]
    return [(curve[max(curve)], max(curve)) for curve in curves if curve]


def read_group(spec: str) -> dict:
    """A comma-separated list of run directories -> their seeds' curves and finals."""
    curves, finals = [], []
    for run_dir in spec.split(","):
        if not os.path.isfile(os.path.join(run_dir, "config.json")):
            raise ConfigError(f"run={run_dir!r} is invalid: it holds no run (no config.json)")
        run_curves = seed_curves(run_dir)
        curves += run_curves
        finals += seed_finals(run_dir, run_curves)
    return {
        "curves": curves,
        "finals": np.asarray([value for value, _ in finals], float),
        "final_steps": sorted({step for _, step in finals}),
    }


def shared_steps(groups: list[dict]) -> list[int]:
    """The evaluation steps every seed of every group has."""
    steps = None
    for group in groups:
        for curve in group["curves"]:
            steps = set(curve) if steps is None else steps & set(curve)
    return sorted(steps or ())


def step_means(group: dict, steps: list[int]) -> list[float]:
    """The group's mean over seeds at each of `steps`."""
    return [float(np.mean([curve[s] for curve in group["curves"]])) for s in steps]


def finite_or_none(values) -> list:
    """values with each infinite bound (a 1-seed group has no interval) as None, which
    JSON writes as null where it would write the non-standard `Infinity`."""
    return [float(v) if np.isfinite(v) else None for v in values]


def interval_text(low, high) -> str:
    """'low to high', or what stands in for an interval a single seed cannot give."""
    return "no interval from 1 seed" if low is None else f"{low:.1f} to {high:.1f}"


def comparison(groups: list[dict], labels: list[str]) -> dict:
    """The table this prints, as data: step means, finals, intervals (None where a group
    has 1 seed), differences."""
    steps = shared_steps(groups)
    table = {"steps": steps, "groups": []}
    evidence = [evidence_of({}, group["finals"], "return") for group in groups]
    for label, group, seen in zip(labels, groups, evidence):
        diff, low, high = difference(seen, evidence[0])
        table["groups"].append(
            {
                "label": label,
                "seeds": seen["n"],
                "step_means": step_means(group, steps),
                "finals": group["finals"].tolist(),
                "final_steps": group["final_steps"],
                "final_mean": seen["mean"],
                "final_interval": finite_or_none([seen["low"], seen["high"]]),
                "difference_from_first": [float(diff), *finite_or_none([low, high])],
            }
        )
    return table


def print_table(table: dict) -> None:
    width = max(6, *(len(g["label"]) for g in table["groups"])) + 2
    print(f"{'env step':>9s}" + "".join(f"{g['label']:>{width}s}" for g in table["groups"]))
    for i, step in enumerate(table["steps"]):
        print(f"{step:9d}" + "".join(f"{g['step_means'][i]:{width}.1f}" for g in table["groups"]))
    first = table["groups"][0]["label"]
    print(
        f"\nfinal evaluation per seed, mean (95% t interval), difference from {first} (95% Welch)"
    )
    for g in table["groups"]:
        low, high = g["final_interval"]
        diff, dlow, dhigh = g["difference_from_first"]
        seeds = ", ".join(f"{v:.1f}" for v in g["finals"])
        at = "/".join(f"{step // 1000}k" for step in g["final_steps"])
        print(
            f"  {g['label']} (at {at}): {seeds} -> {g['final_mean']:.1f} "
            f"({interval_text(low, high)}); {diff:+.1f} ({interval_text(dlow, dhigh)})"
        )


# The groups' colours, apart from those of the anchors (benchmarks/learning.py).
GROUP_COLORS = ("C0", "C9", "C7", "C8")


def run_env(spec: str) -> str | None:
    """The env of a group's first run (its config.json), for its published anchors."""
    with open(os.path.join(spec.split(",")[0], "config.json")) as f:
        return json.load(f).get("env")


def plot(groups: list[dict], labels: list[str], path: str, title: str, env=None) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.2))
    for i, (label, group) in enumerate(zip(labels, groups)):
        color = GROUP_COLORS[i % len(GROUP_COLORS)]
        for curve in group["curves"]:
            steps = sorted(curve)
            ax.plot(steps, [curve[s] for s in steps], color=color, alpha=0.25, lw=1)
        steps = sorted(set.intersection(*(set(c) for c in group["curves"])))
        ax.plot(steps, step_means(group, steps), color=color, lw=2, marker="o", ms=3, label=label)
    last_step = max(max(c) for g in groups for c in g["curves"] if c)
    if env:
        draw_anchors(ax, env, last_step)
    ax.set_xlabel("env steps")
    ax.set_ylabel("greedy return (periodic evaluation)")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def main(argv=None) -> int:
    parser = OneLineParser(description=__doc__.splitlines()[0])
    parser.add_argument("groups", nargs="+", help="run dirs, comma-joined per setting")
    parser.add_argument("--labels", nargs="+", help="one label per group (default: the dirs)")
    parser.add_argument("--name", default="compare_runs", help="the result files' name")
    parser.add_argument("--title", default="Learning runs compared")
    args = parser.parse_args(argv)
    labels = args.labels or args.groups
    try:
        if len(labels) != len(args.groups):
            raise ConfigError(
                f"labels={labels!r} is invalid: give one per group ({len(args.groups)})"
            )
        groups = [read_group(spec) for spec in args.groups]
        empty = [label for label, g in zip(labels, groups) if not g["finals"].size]
        if empty:
            raise ConfigError(f"groups={empty!r} hold no evaluation yet")
    except ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    table = comparison(groups, labels)
    print_table(table)
    table["runs"] = dict(zip(labels, args.groups))
    result = common.write_result(args.name, table)
    figure = plot(
        groups,
        labels,
        os.path.join(common.RESULTS_DIR, args.name + ".png"),
        args.title,
        env=run_env(args.groups[0]),
    )
    print(f"\nwrote {result} and {figure}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
