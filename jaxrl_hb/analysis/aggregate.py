"""Aggregate a run's lanes: mean and 95% bootstrap interval across seeds per swept value.

A sweep trains (grid points x seeds) lanes in one program and each lane logs its own
records to metrics.jsonl. Lanes that differ only in their seed form a group (one per grid
point; a run without a sweep is one group of all its seeds). For each group and metric
the seeds' curves are put on one env-step grid (`align_curves`) and averaged, with a
percentile bootstrap interval of the mean that resamples seeds (`bootstrap_ci`).

Written into the run directory:
  plots/aggregate_return.png  return curves, one line and shaded interval per group
  plots/aggregate_loss.png    one panel per loss-like metric (loss, q_mean, epsilon, ...)
  summary.csv                 one row per group: final return mean, interval, per-seed finals

    python -m jaxrl_hb.aggregate RUN_DIR   # prints the summary table and the written paths
"""

import csv
import json
import math
import os
import sys
from dataclasses import dataclass

import numpy as np

from jaxrl_hb.analysis.plots import plt, series
from jaxrl_hb.core.errors import EXIT_BAD_INPUT, ConfigError, OneLineParser
from jaxrl_hb.store import rundir
from jaxrl_hb.store.metrics import (
    PLOTTED_METRICS,
    lane_values_of,
    lanes_of,
    read_metrics,
    stored_path,
)

SUMMARY_FILE = "summary.csv"
RETURN_PLOT = "aggregate_return.png"
LOSS_PLOT = "aggregate_loss.png"
# Greedy evaluations measure the policy itself, so they are preferred over training
# episodes (which include exploration) wherever a run logged them.
RETURN_KEYS = ("eval_return", "episode_return")
LOSS_KEYS = (*PLOTTED_METRICS, "episode_length")
N_RESAMPLES = 2000
CONFIDENCE = 0.95
# Curves with more distinct env steps than this are averaged in bins (see align_curves):
# enough resolution for a 6-inch figure, and it evens out per-chunk noise.
MAX_POINTS = 100
# A lane without any greedy evaluation is scored by its last 10% of training episodes.
FINAL_FRACTION = 0.1


@dataclass(frozen=True)
class Group:
    """Lanes that share every swept value and differ only in their seed."""

    values: dict  # swept field -> value; {} for a run without a sweep
    lanes: tuple  # lane indices, in log order
    seeds: tuple  # the seed of each of those lanes

    @property
    def label(self) -> str:
        point = ", ".join(f"{k}={v}" for k, v in self.values.items()) or "run"
        n = len(self.seeds)
        return f"{point} (n={n} seed{'' if n == 1 else 's'})"


def group_lanes(
    by_lane: dict[int, list[dict]], sweep_names=None, default_seed: int = 0
) -> list[Group]:
    """Group lanes by their swept values, groups in the order of their first lane.

    sweep_names: the swept fields (config.sweep's names). None: every sweepable field
    found in the records, i.e. all lane keys but seed and lane (they are written by
    `config.lane_values`); metric names are never mistaken for one.
    default_seed: the seed of a lane whose records carry none (a single run logs no seed).
    """
    firsts = {lane: rows[0] for lane, rows in by_lane.items()}
    if sweep_names is None:
        found = {k: None for row in firsts.values() for k in lane_values_of(row) if k != "seed"}
        sweep_names = list(found)
    members: dict[tuple, tuple[dict, list, list]] = {}
    for lane, row in firsts.items():
        values = {name: row[name] for name in sweep_names if name in row}
        entry = members.setdefault(tuple(values.items()), (values, [], []))
        entry[1].append(lane)
        entry[2].append(row.get("seed", default_seed))
    return [Group(values, tuple(lanes), tuple(seeds)) for values, lanes, seeds in members.values()]


def align_curves(series, max_points: int = MAX_POINTS, end=None):
    """Put the seeds' curves of one metric on one shared env-step grid.

    series: one (steps [k_i], values [k_i]) pair per seed, null values already dropped
    (k_i may differ: sparse metrics are logged only in some chunks).
    end: grid points after this env step are dropped (the end of the shortest lane's log).
    Returns (grid [points], values [seeds, points]), with no NaN in values.

    The grid is the union of the seeds' env steps when there are at most `max_points` of
    them, else `max_points` equal bins over their range (grid = bin centres) and a seed's
    value in a bin is the mean of what it logged there. A grid point where a seed logged
    nothing takes that seed's previous value (forward fill): a sparse series such as
    episode_return, logged only in chunks where an episode ended, thus reads "the latest
    return" at every point, which is what a learning curve shows, instead of averaging
    seeds over different subsets of points. Points before every seed has logged once are
    dropped, so each remaining point averages all seeds.
    """
    arrays = [(np.asarray(s, np.float64), np.asarray(v, np.float64)) for s, v in series]
    if end is not None:
        arrays = [(s[s <= end], v[s <= end]) for s, v in arrays]
    steps = np.unique(np.concatenate([s for s, _ in arrays] + [np.empty(0)]))
    if steps.size == 0:
        return steps, np.empty((len(arrays), 0))
    edges = None if steps.size <= max_points else np.linspace(steps[0], steps[-1], max_points + 1)
    grid = steps if edges is None else (edges[:-1] + edges[1:]) / 2

    def bin_of(s):
        if edges is None:
            return np.searchsorted(grid, s)  # exact: every step is a grid point
        return np.clip(np.searchsorted(edges, s, side="right") - 1, 0, max_points - 1)

    out = np.full((len(arrays), grid.size), np.nan)
    positions = np.arange(grid.size)
    for row, (s, v) in zip(out, arrays):
        index = bin_of(s)
        counts = np.bincount(index, minlength=grid.size)
        sums = np.bincount(index, weights=v, minlength=grid.size)
        means = np.divide(sums, counts, out=np.full(grid.size, np.nan), where=counts > 0)
        # Index of the latest filled point at or before each point (-1: none yet).
        latest = np.maximum.accumulate(np.where(counts > 0, positions, -1))
        row[:] = np.where(latest >= 0, means[np.maximum(latest, 0)], np.nan)
    complete = ~np.isnan(out).any(axis=0)
    return grid[complete], out[:, complete]


def bootstrap_ci(values, n_resamples: int = N_RESAMPLES, confidence: float = CONFIDENCE, seed=0):
    """Mean over seeds and a percentile bootstrap interval of that mean.

    values: [seeds, points] (or [seeds] for one point), finite.
    Returns (mean, low, high), each [points] (scalars for 1-D input).

    Each resample draws `seeds` whole rows with replacement, so every point of a curve is
    resampled with the same seeds (seeds are the independent unit, not points). The
    interval is the (1 - confidence)/2 and (1 + confidence)/2 quantiles of the resampled
    means; numpy's Generator with a fixed `seed` makes it reproducible. One seed gives
    a zero-width interval at the value: there is nothing to resample.
    """
    values = np.asarray(values, dtype=np.float64)
    if values.ndim not in (1, 2) or values.shape[0] == 0:
        raise ValueError(f"values must be [seeds] or [seeds, points], got shape {values.shape}")
    if not np.all(np.isfinite(values)):
        raise ValueError("values must be finite (drop or fill missing points first)")
    n = values.shape[0]
    mean = values.mean(axis=0)
    if n == 1:
        return mean, mean.copy(), mean.copy()
    rng = np.random.default_rng(seed)
    # Drawing n of n seeds with replacement is the same as multinomial counts per seed;
    # the resampled means are then one matrix product [resamples, n] @ [n, points] and
    # never need a [resamples, n, points] array (long curves, many resamples).
    counts = rng.multinomial(n, np.full(n, 1.0 / n), size=n_resamples)
    means = counts @ values.reshape(n, -1) / n
    alpha = (1.0 - confidence) / 2
    low, high = np.quantile(means, [alpha, 1.0 - alpha], axis=0).reshape(2, *mean.shape)
    # Sums in another order can differ from `mean` in the last bit (a constant input);
    # keep low <= mean <= high exact for the plots and the table.
    return mean, np.minimum(low, mean), np.maximum(high, mean)


def group_curve(by_lane: dict, group: Group, key: str, max_points: int = MAX_POINTS):
    """One metric of a group across its seeds: {"steps", "mean", "low", "high"} [points].

    None when some seed has not logged `key` yet (or not at all, e.g. no eval_return).
    """
    per_seed = [series(by_lane[lane], key) for lane in group.lanes]
    if any(len(steps) == 0 for steps, _ in per_seed):
        return None
    # A run still writing a chunk may have logged it for some lanes only; forward-filling
    # the others past the end of their log would invent values.
    end = min(max(r["env_step"] for r in by_lane[lane]) for lane in group.lanes)
    steps, values = align_curves(per_seed, max_points, end)
    if steps.size == 0:
        return None
    mean, low, high = bootstrap_ci(values)
    return {"steps": steps, "mean": mean, "low": low, "high": high}


def lane_final(rows: list[dict], eval_lane: dict | None = None) -> tuple[float, str]:
    """A lane's final return and its source: (value, "eval.json" | "eval_return" |
    "episode_return" | "none").

    Preferred: the lane's greedy evaluation after training (eval.json), then its last
    periodic greedy eval, then the mean of its last 10% (at least one) of training episode
    returns: a single training episode, played with exploration, says little on its own.
    """
    if eval_lane is not None:
        return float(eval_lane["return_mean"]), rundir.EVAL_FILE
    evals = [r["eval_return"] for r in rows if r.get("eval_return") is not None]
    if evals:
        return float(evals[-1]), "eval_return"
    returns = [r["episode_return"] for r in rows if r.get("episode_return") is not None]
    if returns:
        tail = returns[-max(1, math.ceil(FINAL_FRACTION * len(returns))) :]
        return float(np.mean(tail)), "episode_return"
    return math.nan, "none"


def find_eval_lane(eval_data: dict | None, lane_values: dict, num_lanes: int) -> dict | None:
    """The eval.json entry whose seed and swept values are `lane_values`, if there is one."""
    if not eval_data:
        return None
    entries = eval_data.get("lanes")
    if entries is None:  # an eval.json without per-lane entries: the run's own summary
        return eval_data if num_lanes == 1 and "return_mean" in eval_data else None
    for entry in entries:
        if all(entry.get(k) == v for k, v in lane_values.items()):
            return entry
    return entries[0] if num_lanes == 1 and len(entries) == 1 else None


def group_finals(group: Group, by_lane: dict, eval_data: dict | None) -> list[tuple]:
    """(seed, final return, its source, the lane's eval.json entry or None) per lane of
    the group, in lane order (see `lane_final` and `find_eval_lane`)."""
    finals = []
    for lane, seed in zip(group.lanes, group.seeds):
        entry = find_eval_lane(eval_data, {"seed": seed, **group.values}, len(by_lane))
        finals.append((seed, *lane_final(by_lane[lane], entry), entry))
    return finals


def summary_rows(groups: list[Group], by_lane: dict, eval_data: dict | None = None) -> list[dict]:
    """One row per group: its swept values, n_seeds, the final return's mean, ci_low,
    ci_high, their source(s) and `final_seed<S>` per seed (see `lane_final`)."""
    rows = []
    for group in groups:
        lanes = group_finals(group, by_lane, eval_data)
        finals = {seed: value for seed, value, _, _ in lanes}
        sources = [source for _, _, source, _ in lanes]
        known = np.array([v for v in finals.values() if not math.isnan(v)])
        if known.size:
            mean, low, high = (float(x) for x in bootstrap_ci(known))
        else:
            mean = low = high = math.nan
        rows.append(
            {
                **group.values,
                "n_seeds": len(group.seeds),
                "final_return_mean": mean,
                "ci_low": low,
                "ci_high": high,
                "source": "+".join(dict.fromkeys(sources)),
                **{f"final_seed{seed}": value for seed, value in finals.items()},
            }
        )
    return rows


def summary_columns(rows: list[dict]) -> list[str]:
    """Column order of the summary: every key of every row, first appearance first."""
    return list(dict.fromkeys(k for row in rows for k in row))


def write_summary_csv(rows: list[dict], path: str) -> str:
    """summary.csv from `summary_rows` (floats in full precision; a missing seed empty)."""
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=summary_columns(rows), restval="")
        writer.writeheader()
        writer.writerows(rows)
    return path


def format_table(rows: list[dict]) -> str:
    """The summary as aligned text, one line per group under a header."""
    columns = summary_columns(rows)
    # Returns in two decimals; swept values as given (a learning rate of 1e-4 is no 0.00).
    results = {"final_return_mean", "ci_low", "ci_high"}

    def cell(column: str, value) -> str:
        if value is None:
            return ""
        if column in results or column.startswith("final_seed"):
            return f"{value:.2f}"
        return str(value)

    cells = [columns] + [[cell(c, row.get(c)) for c in columns] for row in rows]
    widths = [max(len(line[i]) for line in cells) for i in range(len(columns))]
    return "\n".join(
        "  ".join(text.rjust(width) for text, width in zip(line, widths)).rstrip() for line in cells
    )


def _draw(ax, curve: dict, color: str, label: str | None, markers: bool) -> None:
    ax.plot(curve["steps"], curve["mean"], "o-" if markers else "-", ms=3, color=color, label=label)
    ax.fill_between(curve["steps"], curve["low"], curve["high"], color=color, alpha=0.25, lw=0)


# What a return is, per env, for the y axis.
RETURN_UNITS = {"breakout": "game score, 5 lives, unclipped", "hopper": "episode return"}


def plot_returns(
    curves: list, path: str, key: str, title: str, unit: str = "return", marks=(), caption=""
) -> str:
    """aggregate_return.png: curves is one (label, curve or None) per group.

    marks: (group index, value, label) drawn as a dashed level in that group's colour
    (e.g. what a paper reports); caption: a line of small text under the axes.
    """
    fig, ax = plt.subplots(figsize=(6, 4), dpi=100)
    for index, (label, curve) in enumerate(curves):
        if curve is not None:
            # Periodic evals are a few points: markers show where they were measured.
            _draw(ax, curve, f"C{index}", label, markers=key == "eval_return")
    for index, value, label in marks:
        ax.axhline(value, color=f"C{index}", ls="--", lw=1, label=label)
    if ax.lines:
        ax.legend(fontsize="small")
    else:
        ax.text(0.5, 0.5, f"no {key} logged yet", ha="center", transform=ax.transAxes)
    ax.set_xlabel("env steps")
    source = "greedy eval" if key == "eval_return" else "training episodes"
    ax.set_ylabel(f"{unit} ({source})")
    ax.set_title(title, fontsize="medium")
    ax.grid(alpha=0.3)
    fig.tight_layout(rect=(0, 0.06 if caption else 0, 1, 1))
    if caption:
        fig.text(0.01, 0.01, caption, fontsize="x-small", wrap=True)
    fig.savefig(path)
    plt.close(fig)
    return path


def read_run(run_dir: str) -> dict:
    """A run directory's records and lane groups: {"config" (its config.json record, a
    dict; None without one), "records", "by_lane", "groups"}. Raises ConfigError (one
    line) when it holds no metrics."""
    metrics_path = stored_path(os.path.join(run_dir, rundir.METRICS_FILE))
    if not os.path.isdir(run_dir):
        raise ConfigError(f"run dir {run_dir!r} is not a directory")
    if not os.path.isfile(metrics_path):
        raise ConfigError(f"run dir {run_dir!r} has no {rundir.METRICS_FILE}")
    records = read_metrics(metrics_path)
    if not records:
        raise ConfigError(f"{metrics_path!r} holds no records yet")
    # config.json gives the sweep's field order and a single run's seed (its records
    # carry no seed); without it both are read off the records.
    config = rundir.read_config(run_dir, "run_dir") if rundir.is_run_dir(run_dir) else None
    by_lane = lanes_of(records)
    groups = group_lanes(
        by_lane,
        sweep_names=[name for name, _ in config["sweep"]] if config else None,
        default_seed=config["seed"] if config else 0,
    )
    return {"config": config, "records": records, "by_lane": by_lane, "groups": groups}


def return_curves(run_dir: str) -> dict:
    """A run directory's groups and their return curves, as `aggregate_run` draws them:
    `read_run`'s fields and "curves" (one (label, curve or None) per group),
    "return_key", "unit"."""
    run = read_run(run_dir)
    config, records, by_lane, groups = run["config"], run["records"], run["by_lane"], run["groups"]
    present = {k for k in RETURN_KEYS if any(r.get(k) is not None for r in records)}
    return_key = next((k for k in RETURN_KEYS if k in present), RETURN_KEYS[-1])
    return {
        **run,
        "curves": [(g.label, group_curve(by_lane, g, return_key)) for g in groups],
        "return_key": return_key,
        "unit": RETURN_UNITS.get(config["env"], "return") if config else "return",
    }


def plot_losses(panels: dict, path: str, title: str) -> str:
    """aggregate_loss.png: panels maps a metric to one (label, curve or None) per group."""
    keys = list(panels)
    cols = len(keys) if len(keys) <= 2 else 2 if len(keys) <= 4 else 3
    rows = -(-len(keys) // cols)
    # Small type so that up to six panels fit the same 6x4 inch figure as the returns.
    with plt.rc_context({"font.size": 7}):
        fig, axes = plt.subplots(rows, cols, figsize=(6, 4), dpi=100, squeeze=False)
        for ax, key in zip(axes.flat, keys):
            for index, (label, curve) in enumerate(panels[key]):
                if curve is not None:
                    _draw(ax, curve, f"C{index}", label, markers=False)
            ax.set_xlabel("env steps")
            ax.set_ylabel(key.replace("_", " "))
            ax.grid(alpha=0.3)
        for ax in axes.flat[len(keys) :]:
            ax.set_visible(False)
        if axes[0, 0].lines:
            axes[0, 0].legend(fontsize="x-small")
        fig.suptitle(title)
        fig.tight_layout()
        fig.savefig(path)
    plt.close(fig)
    return path


def read_eval(run_dir: str, records: list[dict]) -> tuple[dict | None, list[str]]:
    """(the run's eval.json or None, notes): a note when it predates the newest records."""
    eval_path = os.path.join(run_dir, rundir.EVAL_FILE)
    if not os.path.isfile(eval_path):
        return None, []
    try:
        with open(eval_path) as f:
            eval_data = json.load(f)
    except json.JSONDecodeError as err:
        raise ConfigError(f"{eval_path!r} is corrupt ({err})") from None
    last_step = max(r["env_step"] for r in records)
    if eval_data.get("env_steps", last_step) >= last_step:
        return eval_data, []
    return eval_data, [
        f"{rundir.EVAL_FILE} is from env step {eval_data['env_steps']:,} but "
        f"{rundir.METRICS_FILE} goes on to {last_step:,} (a resumed run still "
        "training?): final returns are the older evaluation's"
    ]


def aggregate_run(run_dir: str) -> dict:
    """Aggregate a run directory's lanes; write summary.csv and the two figures.

    Returns {"rows": summary rows, "table": them as text, "paths": the files written,
    "groups": group labels, "return_key": the return metric plotted, "notes": caveats}.
    Raises ConfigError (one line) when run_dir is not a directory or has no metrics.
    """
    run = return_curves(run_dir)
    config, records, by_lane, groups = run["config"], run["records"], run["by_lane"], run["groups"]
    eval_data, notes = read_eval(run_dir, records)

    title = f"{config['algo']} {config['env']}" if config else os.path.basename(run_dir.rstrip("/"))
    title += ": mean and 95% bootstrap CI over seeds"
    plots_dir = os.path.join(run_dir, rundir.PLOTS_DIR)
    os.makedirs(plots_dir, exist_ok=True)
    return_key = run["return_key"]
    paths = [
        plot_returns(
            run["curves"], os.path.join(plots_dir, RETURN_PLOT), return_key, title, run["unit"]
        )
    ]
    present = [k for k in LOSS_KEYS if any(r.get(k) is not None for r in records)]
    panels = {key: [(g.label, group_curve(by_lane, g, key)) for g in groups] for key in present}
    if panels:
        paths.append(plot_losses(panels, os.path.join(plots_dir, LOSS_PLOT), title))

    rows = summary_rows(groups, by_lane, eval_data)
    paths.insert(0, write_summary_csv(rows, os.path.join(run_dir, SUMMARY_FILE)))
    return {
        "rows": rows,
        "table": format_table(rows),
        "paths": paths,
        "groups": [g.label for g in groups],
        "return_key": return_key,
        "notes": notes,
    }


def main(argv=None) -> int:
    parser = OneLineParser(
        prog="python -m jaxrl_hb.aggregate",
        description="Aggregate a run's lanes per swept value: mean and 95% bootstrap CI "
        "across seeds (plots/aggregate_*.png) and a summary.csv of final returns.",
    )
    parser.add_argument("run_dir", help="run directory holding metrics.jsonl")
    args = parser.parse_args(argv)
    try:
        result = aggregate_run(args.run_dir)
    except ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as err:  # e.g. a read-only run directory
        print(f"error: {err}", file=sys.stderr)
        return 1
    print(result["table"])
    for note in result["notes"]:
        print(f"note: {note}")
    for path in result["paths"]:
        print(f"wrote {path}")
    return 0
