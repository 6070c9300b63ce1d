"""Lane throughput: a Hopper preset's steady-state env steps/s at several lane counts,
each a real `python -m jaxrl_hb.run --seeds N` in a fresh process.

Every lane trains the preset (by default `default`: 12 envs, 2x128 CrossQ-style learner)
for `--chunks` chunks, learning from the second; the rate is taken between the end of
the second chunk and the end of the last, so neither compilation nor the warm-up chunk
is in it. Printed per preset and lane count: env steps/s per lane, in all, the total
against the preset's first lane count, and with several `--presets` each preset's rate
against the first preset's at the same lane count (measured one after the other).
Results go to benchmarks/results/<--name, default lane_throughput_<backend>>.json.

    python benchmarks/lane_throughput.py --lanes 1 8 64          # on a GPU
    python benchmarks/lane_throughput.py --lanes 1 3 --chunks 4  # on 2 CPU cores
    python benchmarks/lane_throughput.py --lanes 3 --chunks 4 --presets default crossq
    python benchmarks/lane_throughput.py --lanes 3 --chunks 4 \\
        --presets default default:update_ratio=2

A `--presets` entry is a preset, optionally with settings after a colon
(`PRESET:field=value;field=value`, the DDPG config's field names), passed to the run as
its flags (`--field value`).
"""

import json
import os
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(__file__))
from jaxrl_hb.core.errors import OneLineParser  # noqa: E402

from common import split_variant, variant_complaint, write_result  # noqa: E402


def steady_rate(records: list[dict]) -> float:
    """Env steps/s of one lane between its second and its last chunk's records."""
    lane0 = [r for r in records if r.get("lane", 0) == 0]
    first, last = lane0[1], lane0[-1]
    return (last["env_step"] - first["env_step"]) / (last["wall_time"] - first["wall_time"])


def parse_spec(spec: str) -> tuple[str, list[str]]:
    """ "PRESET[:field=value;...]" -> (preset, the run's flags for the settings).

    >>> parse_spec("default:update_ratio=2;batch_size=128")
    ('default', ['--update-ratio', '2', '--batch-size', '128'])
    """
    preset, pairs = split_variant(spec, "--presets")
    return preset, [
        arg for field, value in pairs for arg in ("--" + field.replace("_", "-"), value)
    ]


def measure(lanes: int, chunks: int, preset: str = "default") -> dict:
    """One fresh run of `lanes` seeds of `preset` (a `--presets` entry): its wall time
    and steady env steps/s per lane."""
    from jaxrl_hb.launch.config import from_preset

    name, flags = parse_spec(preset)
    chunk = from_preset(name, algo="ddpg").env_steps_per_chunk  # 3,000 for 12 envs
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "run")
        cmd = [
            sys.executable, "-m", "jaxrl_hb.run", "--algo", "ddpg", "--env", "hopper",
            "--preset", name, *flags, "--seeds", str(lanes),
            "--total-steps", str(chunks * chunk),
            "--learning-starts", str(chunk), "--eval-episodes", "1",
            "--out", out,
        ]  # fmt: skip
        start = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True)
        wall = time.perf_counter() - start
        if proc.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd)} failed:\n{proc.stderr[-2000:]}")
        with open(os.path.join(out, "metrics.jsonl")) as f:
            records = [json.loads(line) for line in f]
    per_lane = steady_rate(records)
    return {
        "preset": preset,
        "lanes": lanes,
        "wall_s": round(wall, 1),
        "env_steps_per_s_per_lane": per_lane,
    }


def main() -> None:
    parser = OneLineParser(description=__doc__.splitlines()[0])
    parser.add_argument("--lanes", type=int, nargs="+", default=[1, 8, 64])
    parser.add_argument("--chunks", type=int, default=5, help="chunks per run (>= 3)")
    parser.add_argument(
        "--presets", nargs="+", default=["default"], help="DDPG presets, PRESET[:field=value;...]"
    )
    parser.add_argument("--name", help="results/<name>.json (lane_throughput_<backend>)")
    args = parser.parse_args()
    if args.chunks < 3:
        parser.error(f"--chunks={args.chunks}: needs >= 3 (one warm-up, one compile, one timed)")
    import dataclasses

    from jaxrl_hb.algos import ALGOS
    from jaxrl_hb.launch.config import from_preset

    offered = ALGOS["ddpg"].presets
    fields = {f.name for f in dataclasses.fields(from_preset("default", algo="ddpg"))}
    for preset in args.presets:
        complaint = variant_complaint(preset, "--presets", offered, fields)
        if complaint:
            parser.error(complaint)
    rows = []
    for preset in args.presets:
        for lanes in args.lanes:
            row = measure(lanes, args.chunks, preset)
            row["env_steps_per_s"] = row["env_steps_per_s_per_lane"] * lanes
            rows.append(row)
            print(f"{preset}, {describe(row, rows)}", flush=True)
    import jax

    write_result(args.name or f"lane_throughput_{jax.default_backend()}", {"rows": rows})


def describe(row: dict, rows: list[dict]) -> str:
    """One measured row as printed: its rates, against the same preset's first lane count
    and, for a later preset, against the first preset at the same lane count."""
    own = [r for r in rows if r["preset"] == row["preset"]][0]
    scaling = row["env_steps_per_s"] / own["env_steps_per_s"]
    text = (
        f"{row['lanes']:>3} lanes: {row['env_steps_per_s_per_lane']:8.1f} env steps/s per "
        f"lane, {row['env_steps_per_s']:9.1f} in all ({scaling:.2f}x "
        f"{own['lanes']} lane{'s' if own['lanes'] > 1 else ''})"
    )
    first = [r for r in rows if r["preset"] == rows[0]["preset"] and r["lanes"] == row["lanes"]]
    if row["preset"] != rows[0]["preset"] and first:
        ratio = row["env_steps_per_s"] / first[0]["env_steps_per_s"]
        text += f", {ratio:.2f}x {rows[0]['preset']}"
    return text + f"; process wall {row['wall_s']:.0f} s"


if __name__ == "__main__":
    main()
