"""The agent metrics of a finished run over its last env steps, per swept value.

What the experiments' READMEs quote beside the returns: over the last `--last` env steps
(default 20k) of each lane, the mean TD loss, mean Q and episode length, then per value
the mean over its seeds, and the normalised loss (the signal that compares discount
factors, see `jaxrl_hb.store.metrics`) as that TD loss over that mean Q squared. A ratio of
the means, not a mean of the per-record ratios: a Q that passes near zero in one record
would swamp the latter.

    python benchmarks/tail_metrics.py experiments/ddpg_gamma/figures/long_run --last 20000
"""

import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from jaxrl_hb.analysis.aggregate import read_run  # noqa: E402
from jaxrl_hb.core.errors import OneLineParser  # noqa: E402
from jaxrl_hb.store.metrics import NORMALISED_LOSS, td_loss  # noqa: E402

LANE_METRICS = ("td_loss", "q_mean", "episode_length")
TAIL_METRICS = ("td_loss", "q_mean", NORMALISED_LOSS, "episode_length")


def lane_tail(rows: list[dict], last_steps: int) -> dict[str, float]:
    """One lane's mean of each of LANE_METRICS over its records after its last env step
    minus `last_steps` (the TD loss under whichever name its algorithm logs); a metric
    with no value there is NaN."""
    end = max(r["env_step"] for r in rows)
    tail = [r for r in rows if r["env_step"] > end - last_steps]
    values: dict[str, list[float]] = {name: [] for name in LANE_METRICS}
    for record in tail:
        loss = td_loss(record)
        if loss is not None:
            values["td_loss"].append(loss)
        for name in LANE_METRICS[1:]:
            if record.get(name) is not None:
                values[name].append(record[name])
    return {name: float(np.mean(v)) if v else float("nan") for name, v in values.items()}


def group_tails(run: dict, last_steps: int) -> list[tuple[str, dict[str, float]]]:
    """Per lane group (swept value): its label and the mean over its seeds of each lane's
    `lane_tail` (seeds without the metric left out; NaN if none has it), and the
    normalised loss of those means."""
    result = []
    for group in run["groups"]:
        lanes = [lane_tail(run["by_lane"][lane], last_steps) for lane in group.lanes]
        means = {}
        for name in LANE_METRICS:
            seen = [lane[name] for lane in lanes if not np.isnan(lane[name])]
            means[name] = float(np.mean(seen)) if seen else float("nan")
        q_mean = means["q_mean"]
        means[NORMALISED_LOSS] = means["td_loss"] / q_mean**2 if q_mean else float("nan")
        result.append((group.label, means))
    return result


def main() -> None:
    parser = OneLineParser(description=__doc__.split("\n")[0])
    parser.add_argument("run_dir")
    parser.add_argument("--last", type=int, default=20_000, help="env steps at the end")
    args = parser.parse_args()
    if args.last <= 0:
        raise SystemExit(f"tail_metrics: --last must be positive, got {args.last}")
    run = read_run(args.run_dir)
    print(f"mean over each lane's last {args.last:,} env steps, then over its seeds:")
    print("| value | " + " | ".join(TAIL_METRICS) + " |")
    print("|---" * (len(TAIL_METRICS) + 1) + "|")
    for label, means in group_tails(run, args.last):
        print(f"| {label} | " + " | ".join(f"{means[n]:.4g}" for n in TAIL_METRICS) + " |")


if __name__ == "__main__":
    main()
