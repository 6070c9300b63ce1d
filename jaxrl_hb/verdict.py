"""Does an experiment confirm the paper's claim? Each swept value against the baseline one.

The paper's claims are comparisons ("0.9 and 0.8 fail", "a smaller memory ends worse",
"600k explores as well as 800k"): each names a direction for some swept values relative
to the first, the paper's own baseline value. experiment.json states them as
`paper.expects`, one entry per swept value in the sweep's order:

    "below" / "above"   the paper says this value ends worse / better than the baseline
    "same"              the paper says it does about as well
    null                the paper says nothing about it (and always for the baseline)

For every group (swept value) the evidence is its final greedy return (eval.json after
training, else the last periodic evaluation) with a 95% percentile bootstrap interval:
over seeds when the group has two or more, else over the final evaluation's games of its
one seed. The games interval only measures game-to-game noise of one trained agent, not
seed-to-seed spread, so the table says which unit it used.

A value *separates* from the baseline when the two intervals are disjoint. Then:
  expected below/above, observed the same direction -> confirmed
  expected below/above, observed the other one      -> refuted
  expected below/above, intervals overlap           -> open (not separated at this budget)
  expected same, intervals overlap                  -> consistent (no separation; intervals
                                                        this wide cannot show sameness)
  expected same, separated                          -> refuted

    python -m jaxrl_hb.verdict experiments/dqn_gamma --budget long
"""

import argparse
import math
import os
import sys

import numpy as np

from jaxrl_hb.config import ConfigError

DIRECTIONS = ("below", "above", "same")
EXIT_BAD_INPUT = 2


def group_evidence(groups, by_lane: dict, eval_data: dict | None) -> list[dict]:
    """Per group: {"label", "values", "mean", "low", "high", "unit" ("seeds" | "games" |
    "none"), "n"} for its final greedy return (see the module docstring)."""
    from jaxrl_hb.aggregate import bootstrap_ci, find_eval_lane, lane_final

    evidence = []
    for group in groups:
        finals, games = [], []
        for lane, seed in zip(group.lanes, group.seeds):
            entry = find_eval_lane(eval_data, {"seed": seed, **group.values}, len(by_lane))
            value, _ = lane_final(by_lane[lane], entry)
            if not math.isnan(value):
                finals.append(value)
            games += list((entry or {}).get("returns") or [])
        if len(finals) >= 2:
            unit, sample = "seeds", finals
        elif games:
            unit, sample = "games", games
        else:
            unit, sample = "none", finals
        mean, low, high = (
            (float(x) for x in bootstrap_ci(np.array(sample))) if sample else (math.nan,) * 3
        )
        evidence.append(
            {
                "label": group.label,
                "values": group.values,
                "mean": mean,
                "low": low,
                "high": high,
                "unit": unit,
                "n": len(sample),
            }
        )
    return evidence


def observed(value: dict, baseline: dict) -> str:
    """ "below" / "above" when value's interval lies wholly under / over the baseline's,
    else "overlaps"."""
    if value["high"] < baseline["low"]:
        return "below"
    if value["low"] > baseline["high"]:
        return "above"
    return "overlaps"


def judge(expected: str | None, seen: str) -> str:
    """The verdict on one value: confirmed, refuted, open, consistent, or "-" (no claim)."""
    if expected is None:
        return "-"
    if expected == "same":
        return "consistent" if seen == "overlaps" else "refuted"
    if seen == "overlaps":
        return "open"
    return "confirmed" if seen == expected else "refuted"


def verdict_rows(evidence: list[dict], expects: list) -> list[dict]:
    """One row per non-baseline group: its evidence, what the paper expects, what was seen
    and the verdict. evidence[0] is the baseline; expects is in the same order."""
    if len(expects) != len(evidence):
        raise ValueError(f"{len(expects)} expectations for {len(evidence)} groups")
    baseline = evidence[0]
    rows = []
    for value, expected in zip(evidence[1:], expects[1:]):
        seen = observed(value, baseline)
        rows.append({**value, "expected": expected, "seen": seen, "verdict": judge(expected, seen)})
    return rows


def _interval(row: dict) -> str:
    return f"{row['mean']:.1f} ({row['low']:.1f}-{row['high']:.1f}, {row['n']} {row['unit']})"


def format_verdict(evidence: list[dict], rows: list[dict], claim: str) -> str:
    """A Markdown table: the baseline's evidence, then each value's and its verdict."""
    lines = [
        f"The paper: {claim}.",
        "",
        "| swept value | final greedy return (95% CI, unit) | the paper expects | seen | verdict |",
        "|---|---|---|---|---|",
        f"| {evidence[0]['label']} (baseline) | {_interval(evidence[0])} | | | |",
    ]
    for row in rows:
        expected = row["expected"] or "no claim"
        lines.append(
            f"| {row['label']} | {_interval(row)} | {expected} | {row['seen']} | "
            f"**{row['verdict']}** |"
        )
    return "\n".join(lines)


def experiment_verdict(folder: str, budget: str, run_dir: str) -> str | None:
    """The verdict table of the experiment in `folder` at `budget` from a run (or kept
    record) in run_dir; None for an experiment without a sweep (nothing to compare).

    Groups are put in the paper's order (`experiment.paper_position`), so the baseline is
    the paper's first value and each group meets its own entry of paper.expects.
    """
    from jaxrl_hb.aggregate import read_eval, return_curves
    from jaxrl_hb.experiment import budget_plan, load_spec, paper_position

    spec = load_spec(folder)
    expects = spec["paper"].get("expects")
    _, _, sweep, _ = budget_plan(spec, budget)
    if not sweep or expects is None:
        return None
    name = next(iter(sweep))  # experiments sweep one field
    if len(expects) != len(spec["sweep"][name]):
        raise ConfigError(
            f"paper.expects has {len(expects)} entries for {len(spec['sweep'][name])} "
            f"values of {name}: give one per value, in the sweep's order"
        )
    bad = [e for e in expects if e is not None and e not in DIRECTIONS]
    if bad:
        raise ConfigError(
            f"paper.expects={bad[0]!r} is invalid: must be one of {list(DIRECTIONS)} or null"
        )
    run = return_curves(run_dir)
    eval_data, _ = read_eval(run_dir, run["records"])
    evidence = group_evidence(run["groups"], run["by_lane"], eval_data)
    positions = [paper_position(spec, budget, e["values"].get(name)) for e in evidence]
    if None in positions:
        value = evidence[positions.index(None)]["values"].get(name)
        raise ConfigError(f"the run's {name}={value!r} is not in the {budget} budget's sweep")
    ordered = sorted(zip(positions, evidence), key=lambda pair: pair[0])
    if ordered[0][0] != 0:
        raise ConfigError(f"the run has no lanes of the baseline {name}={spec['sweep'][name][0]}")
    rows = verdict_rows([e for _, e in ordered], [expects[p] for p, _ in ordered])
    return format_verdict([e for _, e in ordered], rows, spec["paper"]["claim"])


def main(argv=None) -> int:
    from jaxrl_hb.experiment import BUDGETS, record_dir

    parser = argparse.ArgumentParser(
        prog="python -m jaxrl_hb.verdict",
        description="Judge an experiment's run against the paper's claim (a Markdown table).",
    )
    parser.add_argument("folder", help="experiment folder, e.g. experiments/dqn_gamma")
    parser.add_argument("--budget", choices=BUDGETS, default="long")
    parser.add_argument(
        "--run-dir", help="run directory (default: the kept record, figures/<budget>_run)"
    )
    args = parser.parse_args(argv)
    run_dir = args.run_dir or record_dir(os.path.join(args.folder, "figures"), args.budget)
    try:
        table = experiment_verdict(args.folder, args.budget, run_dir)
    except ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    print(table if table is not None else f"{args.folder} sweeps nothing: no verdict to give")
    return 0


if __name__ == "__main__":
    sys.exit(main())
