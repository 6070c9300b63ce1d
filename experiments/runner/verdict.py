"""Does an experiment confirm the paper's claim? Each swept value against the baseline one.

The paper's claims are comparisons ("0.9 and 0.8 fail", "a smaller memory ends worse",
"600k explores as well as 800k"): each names a direction for some swept values relative
to the first, the paper's own baseline value. experiment.json states them as
`paper.expects`, one entry per swept value in the sweep's order:

    "below" / "above"   the paper says this value ends worse / better than the baseline
    "same"              the paper says it does about as well
    null                the paper says nothing about it (and always for the baseline)

Each budget states which *reading* of a seed's return the verdict is judged by, before
its run finishes (`verdict_reading` in experiment.json's budget, `READINGS`):

    "final"  (the default) each seed's final greedy return (eval.json after training,
             else the last periodic evaluation). With one seed, the final evaluation's
             games instead.
    "late"   each seed's mean of its periodic greedy evaluations after `LATE_FRACTION`
             of training. With one seed, those evaluations themselves. One 10-episode
             evaluation of a seed can dip to a tenth of the next (the default Hopper
             preset); a mean of several late ones does not hang on one such dip
             (Agarwal et al. 2021 argue for aggregates over the late training too).

Games or evaluations of one seed only measure the noise of one agent, not seed-to-seed
spread, so the table names the unit. `experiment.experiment_verdict` prints the pre-set
reading's table first and the other reading beside it, named as not the pre-set one.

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

from jaxrl_hb.launch.config import ConfigError

DIRECTIONS = ("below", "above", "same")
CONFIDENCE = 0.95
# What each reading calls its sample, in the verdict table's header.
READINGS = {"final": "final greedy return", "late": "late greedy return"}
# The "late" reading averages the periodic evaluations after this fraction of the run's
# total steps (after 200k of 300k): the last third, where a learning curve has flattened.
LATE_FRACTION = 2 / 3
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


def late_evaluations(rows: list[dict], late_from: float) -> list[float]:
    """One lane's periodic greedy evaluations (eval_return) after env step `late_from`."""
    from experiments.runner.eval_table import lane_evals

    return [value for step, value in lane_evals(rows).items() if step > late_from]


def late_group_evidence(group, by_lane: dict, late_from: float) -> dict:
    """`evidence_of` a group's late reading: each seed's mean of its evaluations after
    `late_from` (seeds without any are left out), or with one seed those evaluations."""
    per_lane = [late_evaluations(by_lane[lane], late_from) for lane in group.lanes]
    means = [float(np.mean(values)) for values in per_lane if values]
    if len(group.lanes) < 2 and per_lane[0]:
        return evidence_of(group.values, per_lane[0], "late evaluations")
    return evidence_of(group.values, means, "seeds")


def group_evidence(
    groups, by_lane: dict, eval_data: dict | None, late_from: float | None = None
) -> list[dict]:
    """`evidence_of` each group's final greedy returns, or with `late_from` (an env step)
    its late reading (see the module docstring)."""
    from jaxrl_hb.analysis.aggregate import group_finals

    if late_from is not None:
        return [late_group_evidence(group, by_lane, late_from) for group in groups]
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


def format_verdict(
    evidence: list[dict], rows: list[dict], claim: str | None, reading: str = "final"
) -> str:
    """A Markdown table: the baseline's evidence, then each value's, its difference from
    the baseline and its verdict; under the line "The paper: <claim>." unless claim is
    None. `reading` (a key of READINGS) names the sample in the header."""
    base = evidence[0]
    lines = [f"The paper: {claim}.", ""] if claim is not None else []
    lines += [
        f"| swept value | {READINGS[reading]} (95% t interval) | sample | difference from "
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


def late_start(run: dict) -> float:
    """The env step after which a run's evaluations count as late: LATE_FRACTION of its
    config's total_steps (of its last logged step without a config.json)."""
    config = run["config"]
    total = config["total_steps"] if config else max(r["env_step"] for r in run["records"])
    return LATE_FRACTION * total


def source_evidence(source: str, reading: str = "final", run: dict | None = None) -> list[dict]:
    """The groups' evidence under `reading` from a run directory (or a kept record) or,
    for the final reading only, a summary.csv. `run` is `aggregate.read_run(source)` when
    the caller has read it already (a verdict draws both readings from one read)."""
    from jaxrl_hb.analysis.aggregate import read_eval, read_run

    if reading not in READINGS:
        raise ConfigError(f"verdict_reading={reading!r} is invalid: use one of {list(READINGS)}")
    if source.endswith(".csv"):
        if reading != "final":
            raise ConfigError(f"the {reading} reading needs the run's metrics, not {source!r}")
        if not os.path.isfile(source):
            raise ConfigError(f"summary {source!r} does not exist")
        return summary_evidence(source)
    run = run if run is not None else read_run(source)
    if reading == "late":
        return group_evidence(run["groups"], run["by_lane"], None, late_start(run))
    eval_data, _ = read_eval(source, run["records"])
    return group_evidence(run["groups"], run["by_lane"], eval_data)
