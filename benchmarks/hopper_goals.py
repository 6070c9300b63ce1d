"""A Hopper learning run's periodic evaluations judged against the learner goals.

The goals (BENCHMARKS.md, "Hopper presets"), on a run's seeds (its lanes) with periodic
greedy evaluations:

- the mean over seeds at 100k env steps >= 2800, and at 300k >= 3500, read at the
  evaluation step nearest to each (all seeds evaluated there; ties go to the later);
- after 150k, no periodic evaluation of any seed below 60% of that seed's best
  evaluation of the whole run (as read so far);
- the seeds' 300k in <= 60 minutes: lane 0's `wall_time` at its first record at or past
  300k (the run's own clock, which also counts the time it was paused);
- at 1M, the mean of all seeds' periodic evaluations over the last 400k >= 3500, and the
  final evaluation (eval.json, mean over seeds) >= 4000.

A goal the run has not reached yet is printed as "not reached". It prints one line per
goal and writes them to benchmarks/results/<--name, default hopper_goals_<run>>.json.

    python benchmarks/hopper_goals.py benchmarks/results/learning_ddpg/crossq-avg-300k
"""

import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from benchmarks.common import write_result  # noqa: E402
from benchmarks.learning import eval_curves, final_evaluation  # noqa: E402
from benchmarks.paired_evals import dips as lane_dips  # noqa: E402
from jaxrl_hb.core.errors import EXIT_BAD_INPUT, OneLineParser  # noqa: E402
from jaxrl_hb.store.metrics import lanes_of, read_metrics, stored_path  # noqa: E402

Curves = dict[int, list[tuple[int, float]]]  # lane -> [(env_step, greedy return)]

MEAN_GOALS = ((100_000, 2800.0), (300_000, 3500.0))  # (env step, mean over seeds)
DIP_AFTER, DIP_FRACTION = 150_000, 0.6
WALL_STEP, WALL_LIMIT_MIN = 300_000, 60.0
LATE_STEP, LATE_WINDOW, LATE_GOAL, FINAL_GOAL = 1_000_000, 400_000, 3500.0, 4000.0


def shared_steps(curves: Curves) -> list[int]:
    """The evaluation steps every lane has, in order."""
    steps = [set(step for step, _ in points) for points in curves.values()]
    return sorted(set.intersection(*steps)) if steps else []


def mean_near(curves: Curves, step: int) -> tuple[int, float] | None:
    """(evaluation step, mean over lanes) at the shared evaluation step nearest `step`,
    ties to the later one; None while the run's next evaluation (one interval after its
    last) would be as near or nearer: the run has not reached `step` yet."""
    steps = shared_steps(curves)
    if not steps:
        return None
    nearest = min(steps, key=lambda s: (abs(s - step), -s))
    interval = steps[1] - steps[0] if len(steps) > 1 else steps[0]
    if nearest == steps[-1] and nearest < step and steps[-1] + interval - step <= step - nearest:
        return None  # the run's next evaluation would be as near or nearer
    values = [value for points in curves.values() for s, value in points if s == nearest]
    return nearest, float(np.mean(values))


def dips(curves: Curves, after: int, fraction: float) -> list[dict]:
    """Every evaluation after `after` below `fraction` of its lane's best evaluation
    (paired_evals.py's dip rule, per lane): [{"lane", "env_step", "value", "best"}]."""
    found = []
    for lane, points in sorted(curves.items()):
        evals = dict(points)
        best = max(evals.values())
        found += [
            {"lane": lane, "env_step": step, "value": evals[step], "best": best}
            for step in lane_dips(evals, after, fraction)
        ]
    return found


def describe_dips(below: list[dict]) -> str:
    """ "N below: lane L V at Sk (best B), ..." of `dips`' rows ("none" when empty)."""
    listed = ", ".join(
        f"lane {d['lane']} {d['value']:.0f} at {d['env_step'] // 1000}k (best {d['best']:.0f})"
        for d in below
    )
    return f"{len(below)} below: {listed or 'none'}"


def late_mean(curves: Curves, last_step: int, window: int) -> float:
    """Mean of every lane's evaluations after `last_step - window`."""
    values = [v for points in curves.values() for s, v in points if s > last_step - window]
    return float(np.mean(values))


def wall_minutes_at(records: list[dict], step: int) -> float | None:
    """Lane 0's wall_time (min) at its first record at or past `step`; None before."""
    rows = [r for r in lanes_of(records)[0] if r["env_step"] >= step]
    return rows[0]["wall_time"] / 60 if rows else None


def goal_rows(records: list[dict], final: dict | None) -> list[dict]:
    """One row per goal: {"goal", "measured", "met"}; measured and met are None for a
    goal the run has not reached."""
    curves = eval_curves(records)
    last = max(r["env_step"] for r in records)  # the run's last step, evaluated or not
    rows = []
    for step, goal in MEAN_GOALS:
        near = mean_near(curves, step)
        rows.append(
            {
                "goal": f"mean at {step // 1000}k >= {goal:.0f}",
                "measured": None if near is None else f"{near[1]:.0f} (at {near[0] // 1000}k)",
                "met": None if near is None else near[1] >= goal,
            }
        )
    below = dips(curves, DIP_AFTER, DIP_FRACTION)
    rows.append(
        {
            "goal": f"no evaluation after {DIP_AFTER // 1000}k below "
            f"{DIP_FRACTION:.0%} of its seed's best",
            "measured": None if last <= DIP_AFTER else describe_dips(below),
            "met": None if last <= DIP_AFTER else not below,
        }
    )
    minutes = wall_minutes_at(records, WALL_STEP)
    rows.append(
        {
            "goal": f"{WALL_STEP // 1000}k in <= {WALL_LIMIT_MIN:.0f} min (run clock)",
            "measured": None if minutes is None else f"{minutes:.1f} min",
            "met": None if minutes is None else minutes <= WALL_LIMIT_MIN,
        }
    )
    reached = last >= LATE_STEP
    late = late_mean(curves, last, LATE_WINDOW) if reached else None
    rows.append(
        {
            "goal": f"mean of the evaluations over the last {LATE_WINDOW // 1000}k "
            f"at {LATE_STEP // 1_000_000}M >= {LATE_GOAL:.0f}",
            "measured": None if late is None else f"{late:.0f}",
            "met": None if late is None else late >= LATE_GOAL,
        }
    )
    final_met = reached and final is not None and final["env_step"] >= LATE_STEP
    rows.append(
        {
            "goal": f"final evaluation at {LATE_STEP // 1_000_000}M >= {FINAL_GOAL:.0f}",
            "measured": f"{final['mean']:.0f}" if final_met else None,
            "met": final["mean"] >= FINAL_GOAL if final_met else None,
        }
    )
    return rows


def describe(row: dict) -> str:
    verdict = {True: "met", False: "NOT met", None: "not reached"}[row["met"]]
    measured = f": {row['measured']}" if row["measured"] is not None else ""
    return f"{row['goal']}: {verdict}{measured}"


def main() -> int:
    parser = OneLineParser(description=__doc__.split("\n")[0])
    parser.add_argument("run_dir", help="a DDPG run directory with periodic evaluations")
    parser.add_argument("--name", help="result file name (default hopper_goals_<run>)")
    args = parser.parse_args()
    path = os.path.join(args.run_dir, "metrics.jsonl")
    if not os.path.isfile(stored_path(path)):
        print(f"error: run_dir={args.run_dir!r} has no metrics.jsonl", file=sys.stderr)
        return EXIT_BAD_INPUT
    records = read_metrics(path)
    if not any("eval_return" in r for r in records):
        print(f"error: run_dir={args.run_dir!r} has no periodic evaluation yet", file=sys.stderr)
        return EXIT_BAD_INPUT
    rows = goal_rows(records, final_evaluation(args.run_dir))
    for row in rows:
        print(describe(row))
    name = args.name or f"hopper_goals_{os.path.basename(os.path.normpath(args.run_dir))}"
    print(f"-> {write_result(name, {'run_dir': args.run_dir, 'goals': rows})}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
