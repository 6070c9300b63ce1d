"""The swept values of a finished run compared on their periodic evaluations after any step.

The verdicts' "late" reading (`experiments.runner.verdict`) averages each seed's evaluations after
two thirds of the run. This prints the same comparison after any `--from-step`: each
seed's mean of the periodic evaluations after it, then per value the mean and 95% t
interval over seeds, and the difference from the first (baseline) value with its 95%
Welch interval, to see how much the verdict hangs on where "late" begins.

    python benchmarks/late_evals.py experiments/ddpg_gamma/figures/long_run --from-step 200000
"""

import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from experiments.runner.verdict import difference, evidence_of, late_evaluations  # noqa: E402
from jaxrl_hb.analysis.aggregate import read_run  # noqa: E402
from jaxrl_hb.core.errors import OneLineParser  # noqa: E402


def late_means(by_lane: dict, lanes: tuple, from_step: int) -> list[float]:
    """Per lane with any evaluation after `from_step`, the mean eval_return of those
    evaluations; lanes without one are left out, as the verdict's late reading does."""
    per_lane = [late_evaluations(by_lane[lane], from_step) for lane in lanes]
    return [float(np.mean(values)) for values in per_lane if values]


def main() -> None:
    parser = OneLineParser(description=__doc__.split("\n")[0])
    parser.add_argument("run_dir")
    parser.add_argument("--from-step", type=int, required=True)
    args = parser.parse_args()
    run = read_run(args.run_dir)
    evidence = []
    for group in run["groups"]:
        means = late_means(run["by_lane"], group.lanes, args.from_step)
        if not means:
            raise SystemExit(
                f"late_evals: {group.label} has no evaluation after env step {args.from_step:,}"
            )
        evidence.append(evidence_of(group.values, means, "seeds"))
        per_seed = ", ".join(f"{m:.0f}" for m in means)
        left_out = len(group.lanes) - len(means)
        note = f" ({left_out} seed(s) without a late evaluation left out)" if left_out else ""
        print(f"{group.label}: per seed {per_seed}{note}")
    print(f"mean of the periodic evaluations after env step {args.from_step:,}:")
    for item in evidence:
        line = f"  {item['label']}: {item['mean']:.0f} ({item['low']:.0f} to {item['high']:.0f})"
        if item is not evidence[0]:
            diff, low, high = difference(item, evidence[0])
            line += f"; difference {diff:.0f} ({low:.0f} to {high:.0f}, 95% Welch)"
        print(line)


if __name__ == "__main__":
    main()
