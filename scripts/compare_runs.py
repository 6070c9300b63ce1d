"""Compare the metrics.jsonl and eval.json of runs made before and after a change.

    python scripts/compare_runs.py BEFORE_DIR AFTER_DIR   (each holding ddpg/, dqn/, ...)

For every run folder in BEFORE_DIR: whether each record is bit-identical (wall_time
ignored), else the largest relative difference per field. Exit 1 if any differs.
"""

import json
import math
import os
import sys

IGNORED = {"wall_time", "train_seconds"}


def records(run_dir):
    with open(os.path.join(run_dir, "metrics.jsonl")) as f:
        metrics = [json.loads(line) for line in f if line.strip()]
    with open(os.path.join(run_dir, "eval.json")) as f:
        final = json.load(f)
    return metrics, final


def differences(a, b, path=""):
    """[(path, a, b)] of the leaves where the two JSON values differ."""
    if isinstance(a, dict) and isinstance(b, dict):
        out = [(f"{path}.{k}", a.get(k), b.get(k)) for k in set(a) ^ set(b) if k not in IGNORED]
        for key in set(a) & set(b) - IGNORED:
            out += differences(a[key], b[key], f"{path}.{key}")
        return out
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        return [d for i, (x, y) in enumerate(zip(a, b)) for d in differences(x, y, f"{path}[{i}]")]
    same = a == b or (
        isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b)
    )
    return [] if same else [(path, a, b)]


def main(before, after) -> int:
    status = 0
    for name in sorted(os.listdir(before)):
        metrics_a, eval_a = records(os.path.join(before, name))
        metrics_b, eval_b = records(os.path.join(after, name))
        diffs = differences(
            {"metrics": metrics_a, "eval": eval_a}, {"metrics": metrics_b, "eval": eval_b}
        )
        if not diffs:
            print(f"{name}: bit-identical ({len(metrics_a)} metrics records and eval.json)")
            continue
        status = 1
        print(f"{name}: {len(diffs)} values differ")
        for path, x, y in diffs[:20]:
            rel = (
                abs(x - y) / max(abs(x), 1e-12)
                if isinstance(x, float) and isinstance(y, float)
                else None
            )
            print(f"  {path}: {x} vs {y}" + (f" (relative {rel:.1e})" if rel is not None else ""))
    return status


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:3]))
