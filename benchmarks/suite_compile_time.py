"""How much of the test suite's time is compiling: a summary of a compile-time report.

    JAXRL_HB_COMPILE_REPORT=/tmp/compile.jsonl python -m pytest -q
    python benchmarks/suite_compile_time.py /tmp/compile.jsonl [--workers 2] [--top 15]

The report (tests/compile_time.py) has one line per test: its wall time (setup, call and
teardown) and the seconds this process spent tracing, lowering and compiling in it. The
summary compares the suite's test time with its compile time, by file and for the
slowest tests, and divides each by the number of workers: the compile time per worker is
the least wall time the suite can take with these programs compiled as they are.
Subprocess runs (the CLI tests) are counted in wall time only.
"""

import collections
import json

from jaxrl_hb.core.errors import OneLineParser

STAGES = ("trace_s", "lower_s", "compile_s")


def read_report(path: str) -> list[dict]:
    with open(path) as f:
        return [json.loads(line) for line in f if line.strip()]


def by_file(rows: list[dict]) -> dict[str, dict[str, float]]:
    """{test file: {"wall_s": sum, "jit_s": sum of the three stages, "tests": n}}."""
    files: dict[str, dict[str, float]] = collections.defaultdict(
        lambda: {"wall_s": 0.0, "jit_s": 0.0, "tests": 0}
    )
    for row in rows:
        entry = files[row["test"].split("::")[0]]
        entry["wall_s"] += row["wall_s"]
        entry["jit_s"] += sum(row[stage] for stage in STAGES)
        entry["tests"] += 1
    return dict(files)


def main(argv=None) -> None:
    parser = OneLineParser(description=__doc__.splitlines()[0])
    parser.add_argument("report")
    parser.add_argument("--workers", type=int, default=2, help="xdist workers of the run")
    parser.add_argument("--top", type=int, default=15)
    args = parser.parse_args(argv)
    rows = read_report(args.report)
    wall = sum(row["wall_s"] for row in rows)
    stage_sums = {stage: sum(row[stage] for row in rows) for stage in STAGES}
    jit = sum(stage_sums.values())
    compiles = sum(row["compiles"] for row in rows)
    print(f"{len(rows)} tests, {wall:.0f} s of test time ({wall / args.workers:.0f} s per worker)")
    print(
        f"in-process jit: {jit:.0f} s ({100 * jit / wall:.0f}% of test time; "
        f"{jit / args.workers:.0f} s per worker) in {compiles} XLA compiles: "
        + ", ".join(f"{stage[:-2]} {seconds:.0f} s" for stage, seconds in stage_sums.items())
    )
    print(f"\n{'file':<36} {'tests':>5} {'wall s':>8} {'jit s':>8} {'jit %':>6}")
    files = sorted(by_file(rows).items(), key=lambda kv: -kv[1]["wall_s"])
    for name, entry in files:
        share = 100 * entry["jit_s"] / max(entry["wall_s"], 1e-9)
        print(
            f"{name:<36} {entry['tests']:>5} {entry['wall_s']:>8.1f} {entry['jit_s']:>8.1f}"
            f" {share:>5.0f}%"
        )
    print(f"\nthe {args.top} slowest tests:")
    for row in sorted(rows, key=lambda r: -r["wall_s"])[: args.top]:
        jit_s = sum(row[stage] for stage in STAGES)
        wall_s, count = row["wall_s"], row["compiles"]
        print(f"{wall_s:>7.1f} s wall, {jit_s:>6.1f} s jit ({count:>3})  {row['test']}")


if __name__ == "__main__":
    main()
