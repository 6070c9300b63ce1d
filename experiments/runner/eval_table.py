"""A run's periodic greedy evaluations as a markdown table, for the experiments' READMEs.

One row per swept value (its seeds together, as `aggregate` groups them), one column per
periodic evaluation (`eval_return`, every `--every` env steps), each cell the mean over
the value's seeds at that step; the last column is the final return that summary.csv
gives (the greedy evaluation after training, eval.json, when there is one).

    python -m experiments.runner.eval_table RUN_DIR [--every 30000] [--seeds]

With --seeds every cell also lists the seeds' own values, in seed order.
"""

import sys

import numpy as np

from jaxrl_hb.analysis.aggregate import EXIT_BAD_INPUT, Group, group_finals, read_eval, read_run
from jaxrl_hb.analysis.table_numbers import decimals_for
from jaxrl_hb.analysis.table_numbers import format_return as number
from jaxrl_hb.core.errors import OneLineParser
from jaxrl_hb.launch.config import ConfigError

EVAL_KEY = "eval_return"
# An Atari env_step is an agent step (4 emulator frames), as the experiments call it.
STEP_UNITS = {"breakout": "agent steps"}


def eval_steps(records: list[dict], every: int | None) -> list[int]:
    """The env steps at which some lane logged a periodic evaluation, those a multiple of
    `every` (all of them when None), in order."""
    steps = sorted({r["env_step"] for r in records if r.get(EVAL_KEY) is not None})
    return [s for s in steps if every is None or s % every == 0]


def lane_evals(rows: list[dict]) -> dict[int, float]:
    """One lane's periodic evaluations: {env step: eval_return}."""
    return {r["env_step"]: r[EVAL_KEY] for r in rows if r.get(EVAL_KEY) is not None}


def step_label(step: int) -> str:
    """15000 -> "15k", 1002000 -> "1002k", 150 -> "150"."""
    return f"{step // 1000}k" if step % 1000 == 0 else str(step)


def cell(values: list[float], decimals: int, with_seeds: bool) -> str:
    """The mean of `values` (one per seed, NaN where a seed has none), and with_seeds the
    values themselves."""
    present = [v for v in values if not np.isnan(v)]
    text = number(float(np.mean(present)) if present else np.nan, decimals)
    if with_seeds and len(values) > 1:
        text += " (" + " / ".join(number(v, decimals) for v in values) + ")"
    return text


def row_label(group: Group) -> str:
    """`gamma 0.99` for a group of a gamma sweep; `run` for a run that sweeps nothing."""
    return ", ".join(f"{k} {v}" for k, v in group.values.items()) or "run"


def eval_table(run_dir: str, every: int | None = None, with_seeds: bool = False) -> str:
    """The markdown table of `run_dir`'s periodic evaluations (see the module docstring).

    Raises ConfigError (one line) when run_dir holds no metrics or no periodic evaluation
    at a multiple of `every`.
    """
    run = read_run(run_dir)
    records, by_lane, groups = run["records"], run["by_lane"], run["groups"]
    steps = eval_steps(records, every)
    if not steps:
        at = f" at a multiple of {every:,} env steps" if every else ""
        raise ConfigError(f"run dir {run_dir!r} logged no {EVAL_KEY}{at}")
    eval_data, _ = read_eval(run_dir, records)
    final_name = "final (`eval.json`)" if eval_data else "final (last periodic)"
    config = run["config"]
    unit = STEP_UNITS.get(config["env"], "env steps") if config else "env steps"
    lines = [
        f"| {unit} | " + " | ".join(map(step_label, steps)) + f" | {final_name} |",
        "|---" * (len(steps) + 2) + "|",
    ]
    table = []  # per group: (label, [per step: per-seed values], per-seed finals)
    for group in groups:
        at_step = [lane_evals(by_lane[lane]) for lane in group.lanes]
        finals = [final for _, final, _, _ in group_finals(group, by_lane, eval_data)]
        columns = [[lane.get(s, np.nan) for lane in at_step] for s in steps]
        table.append((row_label(group), columns, finals))
    every_value = [v for _, columns, finals in table for c in (*columns, finals) for v in c]
    decimals = decimals_for(every_value)
    for label, columns, finals in table:
        cells = [cell(values, decimals, with_seeds) for values in columns]
        cells.append(f"**{cell(finals, decimals, with_seeds)}**")
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = OneLineParser(
        prog="python -m experiments.runner.eval_table",
        description="Print a run's periodic greedy evaluations as a markdown table: "
        "mean over seeds per swept value and evaluation step, then the final return.",
    )
    parser.add_argument("run_dir", help="run directory holding metrics.jsonl(.gz)")
    parser.add_argument(
        "--every", type=int, help="only evaluations at multiples of this many env steps"
    )
    parser.add_argument("--seeds", action="store_true", help="list each seed's value too")
    args = parser.parse_args(argv)
    if args.every is not None and args.every <= 0:
        print(f"error: --every must be positive, got {args.every}", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        print(eval_table(args.run_dir, args.every, args.seeds))
    except ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    return 0


if __name__ == "__main__":
    sys.exit(main())
