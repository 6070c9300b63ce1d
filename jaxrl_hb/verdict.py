"""Does an experiment confirm the paper's claim? Each swept value against the baseline one.

The paper's claims are comparisons ("0.9 and 0.8 fail", "a smaller memory ends worse",
"600k explores as well as 800k"): each names a direction for some swept values relative
to the first, the paper's own baseline value. experiment.json states them as
`paper.expects`, one entry per swept value in the sweep's order:

    "below" / "above"   the paper says this value ends worse / better than the baseline
    "same"              the paper says it does about as well
    null                the paper says nothing about it (and always for the baseline)

For every group (swept value) the sample is its final greedy return per seed (eval.json
after training, else the last periodic evaluation) when it has two or more seeds, else
the final evaluation's games of its one seed. The games only measure game-to-game noise
of one trained agent, not seed-to-seed spread, so the table names the unit.

A value *separates* from the baseline when the 95% Welch interval of the difference of
the two means excludes 0 (Student t with Welch-Satterthwaite degrees of freedom). The
summary's bootstrap intervals are not used for this: over 2 seeds a percentile bootstrap
is just the range of the two, and two such ranges are disjoint by chance a third of the
time. A group of one value (one seed, no games) cannot be tested and never separates.
  expected below/above, separated the same way  -> confirmed
  expected below/above, separated the other way -> refuted
  expected below/above, not separated           -> open (not at this budget)
  expected same, not separated                  -> consistent (intervals this wide cannot
                                                   show sameness, only fail to refute it)
  expected same, separated                      -> refuted

An experiment's verdict (its spec, budget and run put together) is
`experiment.experiment_verdict`; `python experiments/<name>/run.py --budget B --verdict`
prints it.
"""

import csv
import math
import os

import numpy as np
from scipy import stats

from jaxrl_hb.config import ConfigError

DIRECTIONS = ("below", "above", "same")
CONFIDENCE = 0.95
# summary.csv's columns that are not swept values (see aggregate.summary_rows).
SUMMARY_FIXED = ("n_seeds", "final_return_mean", "ci_low", "ci_high", "source")


def evidence_of(values: dict, sample, unit: str) -> dict:
    """{"label", "values", "sample" [n], "unit", "n", "mean", "low", "high"}: the
    sample's mean and 95% Student t interval (infinite for fewer than 2 values)."""
    label = ", ".join(f"{name}={value}" for name, value in values.items()) or "run"
    sample = np.asarray(sample, np.float64)
    n = sample.size
    mean = float(sample.mean()) if n else math.nan
    half = math.inf
    if n >= 2:
        half = float(stats.t.ppf((1 + CONFIDENCE) / 2, n - 1) * sample.std(ddof=1) / math.sqrt(n))
    return {
        "label": label,
        "values": values,
        "sample": sample,
        "unit": unit,
        "n": n,
        "mean": mean,
        "low": mean - half,
        "high": mean + half,
    }


def group_evidence(groups, by_lane: dict, eval_data: dict | None) -> list[dict]:
    """`evidence_of` each group's final greedy returns (see the module docstring)."""
    from jaxrl_hb.aggregate import group_finals

    evidence = []
    for group in groups:
        lanes = group_finals(group, by_lane, eval_data)
        finals = [value for _, value, _, _ in lanes if not math.isnan(value)]
        games = [g for _, _, _, entry in lanes for g in (entry or {}).get("returns") or []]
        if len(finals) < 2 and games:
            evidence.append(evidence_of(group.values, games, "games"))
        else:
            evidence.append(evidence_of(group.values, finals, "seeds"))
    return evidence


def _number(text: str):
    """A swept value read back from summary.csv: an int where it is one (memory sizes)."""
    value = float(text)
    return int(value) if value.is_integer() else value


def summary_evidence(path: str) -> list[dict]:
    """`group_evidence` from a summary.csv (`aggregate.summary_rows`: each row's swept
    values and final return per seed), for budgets whose run was not kept."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    evidence = []
    for row in rows:
        seeds = [k for k in row if k.startswith("final_seed") and row[k] != ""]
        swept = [k for k in row if k not in SUMMARY_FIXED and not k.startswith("final_seed")]
        values = {k: _number(row[k]) for k in swept}
        evidence.append(evidence_of(values, [float(row[k]) for k in seeds], "seeds"))
    return evidence


def difference(value: dict, baseline: dict) -> tuple[float, float, float]:
    """(mean difference value - baseline, its 95% Welch interval low, high); an infinite
    interval when either sample has fewer than 2 values."""
    diff = value["mean"] - baseline["mean"]
    a, b = value["sample"], baseline["sample"]
    if a.size < 2 or b.size < 2:
        return diff, -math.inf, math.inf
    va, vb = a.var(ddof=1) / a.size, b.var(ddof=1) / b.size
    se = math.sqrt(va + vb)
    if se == 0.0:  # both samples constant: the difference is exact
        return diff, diff, diff
    df = (va + vb) ** 2 / (va**2 / (a.size - 1) + vb**2 / (b.size - 1))
    half = float(stats.t.ppf((1 + CONFIDENCE) / 2, df) * se)
    return diff, diff - half, diff + half


def observed(low: float, high: float) -> str:
    """ "below" / "above" when the difference's interval [low, high] lies wholly under /
    over 0, else "overlaps"."""
    if high < 0:
        return "below"
    if low > 0:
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
    """One row per non-baseline group: its evidence, its difference from the baseline
    with the interval, what the paper expects, what was seen and the verdict.
    evidence[0] is the baseline; expects is in the same order."""
    if len(expects) != len(evidence):
        raise ValueError(f"{len(expects)} expectations for {len(evidence)} groups")
    baseline = evidence[0]
    rows = []
    for value, expected in zip(evidence[1:], expects[1:]):
        diff, low, high = difference(value, baseline)
        seen = observed(low, high)
        rows.append(
            {
                **value,
                "diff": diff,
                "diff_low": low,
                "diff_high": high,
                "expected": expected,
                "seen": seen,
                "verdict": judge(expected, seen),
            }
        )
    return rows


def _interval(mean: float, low: float, high: float) -> str:
    if math.isinf(low) or math.isinf(high):
        return f"{mean:.1f} (no interval: 1 value)"
    return f"{mean:.1f} ({low:.1f} to {high:.1f})"


def format_verdict(evidence: list[dict], rows: list[dict], claim: str) -> str:
    """A Markdown table: the baseline's evidence, then each value's, its difference from
    the baseline and its verdict."""
    base = evidence[0]
    lines = [
        f"The paper: {claim}.",
        "",
        "| swept value | final greedy return (95% t interval) | sample | difference from "
        "the baseline (95% Welch interval) | the paper expects | seen | verdict |",
        "|---|---|---|---|---|---|---|",
        f"| {base['label']} (baseline) | {_interval(base['mean'], base['low'], base['high'])} "
        f"| {base['n']} {base['unit']} | | | | |",
    ]
    for row in rows:
        lines.append(
            f"| {row['label']} | {_interval(row['mean'], row['low'], row['high'])} | "
            f"{row['n']} {row['unit']} | "
            f"{_interval(row['diff'], row['diff_low'], row['diff_high'])} | "
            f"{row['expected'] or 'no claim'} | {row['seen']} | **{row['verdict']}** |"
        )
    return "\n".join(lines)


def source_evidence(source: str) -> list[dict]:
    """The groups' evidence from a run directory (or a kept record) or a summary.csv."""
    from jaxrl_hb.aggregate import read_eval, read_run

    if source.endswith(".csv"):
        if not os.path.isfile(source):
            raise ConfigError(f"summary {source!r} does not exist")
        return summary_evidence(source)
    run = read_run(source)
    eval_data, _ = read_eval(source, run["records"])
    return group_evidence(run["groups"], run["by_lane"], eval_data)
