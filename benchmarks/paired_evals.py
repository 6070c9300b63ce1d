"""Two runs that trained the same agents, compared on their periodic greedy evaluations.

A setting that changes only what is evaluated (`--actor-average-tau`: a Polyak-averaged
actor) leaves the training bit for bit as it was, so a run with it and a run without it
(same preset, seeds, code and machine) train the same lanes. This checks that they did
(every training record of every lane equal at every step both have), then prints the
evaluations side by side per lane and the dip rule of the Hopper goals: how many
evaluations after `--after` fall below `--fraction` of that lane's best.

Given one run with an averaged actor, it pairs the two evaluations that run records of
the same games: the trained actor's (`eval_return_actor`, as a) and its average's
(`eval_return`, as b).

    python benchmarks/paired_evals.py benchmarks/results/learning_ddpg/default-300k \\
        benchmarks/results/learning_ddpg/default-avg-300k
    python benchmarks/paired_evals.py benchmarks/results/learning_ddpg/walker2d-avg-300k
"""

import math
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from benchmarks.common import write_result  # noqa: E402
from jaxrl_hb.analysis.table_numbers import decimals_for, format_return  # noqa: E402
from jaxrl_hb.core.errors import OneLineParser  # noqa: E402
from jaxrl_hb.store.metrics import read_metrics  # noqa: E402

# What training alone decides: equal in both runs when they trained the same lanes.
# critic_loss is DDPG's; loss (the TD loss) and q_mean are DQN's. A field an algorithm
# does not record reads None in both runs.
TRAINING_FIELDS = (
    "episodes",
    "episode_return",
    "episode_length",
    "updates",
    "critic_loss",
    "loss",
    "q_mean",
)


def by_lane(records: list[dict]) -> dict[int, dict[int, dict]]:
    """{lane: {env_step: record}} of a run's chunk records (lane 0 where none is named)."""
    lanes: dict[int, dict[int, dict]] = {}
    for record in records:
        lanes.setdefault(record.get("lane", 0), {})[record["env_step"]] = record
    return lanes


def same_value(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


def first_training_difference(a: dict, b: dict) -> tuple[int, int, str] | None:
    """(lane, env step, field) of the first training record where the runs differ, over
    the lanes and steps both have; None when every one is equal."""
    for lane in sorted(set(a) & set(b)):
        for step in sorted(set(a[lane]) & set(b[lane])):
            for field in TRAINING_FIELDS:
                if not same_value(a[lane][step].get(field), b[lane][step].get(field)):
                    return lane, step, field
    return None


def evaluations(lane: dict[int, dict], key: str = "eval_return") -> dict[int, float]:
    """{env_step: record[key]} of one lane's records that carry that evaluation."""
    return {s: r[key] for s, r in sorted(lane.items()) if r.get(key) is not None}


def dips(evals: dict[int, float], after: int, fraction: float) -> list[int]:
    """The steps after `after` whose evaluation is below `fraction` of the lane's best
    evaluation (of the whole run)."""
    best = max(evals.values(), default=-math.inf)
    return [
        step for step, value in sorted(evals.items()) if step > after and value < fraction * best
    ]


def main(argv=None) -> int:
    parser = OneLineParser(description=__doc__.split("\n")[0])
    parser.add_argument("run_a", help="run directory (the reference)")
    parser.add_argument(
        "run_b",
        nargs="?",
        help="run directory (the variant); without it, run_a's trained actor against its "
        "averaged actor",
    )
    parser.add_argument("--after", type=int, default=150_000, help="dip rule: env steps after")
    parser.add_argument("--fraction", type=float, default=0.6, help="dip rule: of the best")
    parser.add_argument("--name", default="paired_evals", help="results/<name>.json")
    args = parser.parse_args(argv)
    if args.after < 0:
        parser.error(f"after={args.after} is invalid: must be >= 0")
    if not 0 < args.fraction <= 1:  # nan fails this too
        parser.error(f"fraction={args.fraction} is invalid: must be in (0, 1]")
    runs = {}
    for label, path in (("a", args.run_a), ("b", args.run_b or args.run_a)):
        metrics = os.path.join(path, "metrics.jsonl")
        if not (os.path.isfile(metrics) or os.path.isfile(metrics + ".gz")):
            parser.error(f"{path} holds no metrics.jsonl")
        runs[label] = by_lane(read_metrics(metrics))
    a, b = runs["a"], runs["b"]
    # One run: its two evaluations of the same games (the actor's, then its average's).
    keys = {"a": "eval_return", "b": "eval_return"}
    if args.run_b is None:
        keys["a"] = "eval_return_actor"
        if not any(evaluations(lane, keys["a"]) for lane in a.values()):
            parser.error(
                f"{args.run_a} has no evaluation of a trained actor beside its average "
                "(eval_return_actor): give a second run to pair it with"
            )
    differ = first_training_difference(a, b)
    if differ is not None:
        lane, step, field = differ
        print(f"the runs trained different agents: lane {lane}, env step {step:,}, {field}")
        return 1
    shared = sorted(set(a) & set(b))
    evals = {
        label: {lane: evaluations(run[lane], keys[label]) for lane in shared}
        for label, run in runs.items()
    }
    steps = {lane: set(evals["a"][lane]) & set(evals["b"][lane]) for lane in shared}
    last = min(max(set(a[lane]) & set(b[lane]), default=0) for lane in shared)
    print(f"training records equal in every lane {shared} to env step {last:,}")
    if args.run_b is None:
        print(f"a: {args.run_a}, the trained actor\nb: {args.run_a}, its average")
    else:
        print(f"a: {args.run_a}\nb: {args.run_b}")
    rows = []
    for step in sorted(set.intersection(*steps.values())):
        pairs = [(evals["a"][lane][step], evals["b"][lane][step]) for lane in shared]
        rows.append({"env_step": step, "a": [p[0] for p in pairs], "b": [p[1] for p in pairs]})
    # One rule for the whole table (and the summary lines under it): every return it prints.
    decimals = decimals_for(v for row in rows for v in (*row["a"], *row["b"]))

    def score(value: float) -> str:
        return format_return(value, decimals)

    header = " | ".join(f"lane {lane} a, b" for lane in shared)
    print(f"| env steps | {header} | mean a | mean b |")
    for row in rows:
        mean_a, mean_b = (sum(row[k]) / len(row[k]) for k in ("a", "b"))
        cells = " | ".join(f"{score(x)}, {score(y)}" for x, y in zip(row["a"], row["b"]))
        print(f"| {row['env_step']:,} | {cells} | {score(mean_a)} | {score(mean_b)} |")
    # Both runs read at the same steps only: a run that went on longer is cut to the other.
    paired = {row["env_step"] for row in rows}
    summary = {}
    for label in ("a", "b"):
        read = {
            lane: {s: v for s, v in evals[label][lane].items() if s in paired} for lane in shared
        }
        low = {lane: dips(read[lane], args.after, args.fraction) for lane in shared}
        late = [v for lane in shared for s, v in read[lane].items() if s > args.after]
        summary[label] = {
            "dips": {str(lane): steps for lane, steps in low.items()},
            "mean_after": sum(late) / len(late) if late else None,
        }
        count = sum(len(s) for s in low.values())
        mean = score(summary[label]["mean_after"]) if late else "none"
        print(
            f"{label}: {count} evaluation{'' if count == 1 else 's'} after {args.after:,} below "
            f"{args.fraction:.0%} of its lane's best ({low}); mean of the evaluations after "
            f"it: {mean} "
            f"(the steps both runs evaluated)"
        )
    runs_read = [args.run_a, args.run_b] if args.run_b else [args.run_a]
    write_result(args.name, {"runs": runs_read, "keys": keys, "rows": rows, **summary})
    return 0


if __name__ == "__main__":
    sys.exit(main())
