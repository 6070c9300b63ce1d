"""Lane throughput: the default Hopper preset's steady-state env steps/s at several lane
counts, each a real `python -m jaxrl_hb.run --seeds N` in a fresh process.

Every lane trains the default preset (12 envs, 2x128 CrossQ-style learner) for
`--chunks` chunks, learning from the second; the rate is taken between the end of the
second chunk and the end of the last, so neither compilation nor the warm-up chunk is in
it. Printed per lane count: env steps/s per lane, in all, and the total against 1 lane.
Results go to benchmarks/results/lane_throughput_<backend>.json.

    python benchmarks/lane_throughput.py --lanes 1 8 64          # on a GPU
    python benchmarks/lane_throughput.py --lanes 1 3 --chunks 4  # on 2 CPU cores
"""

import json
import os
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(__file__))
from jaxrl_hb.core.errors import OneLineParser  # noqa: E402

from common import write_result  # noqa: E402

CHUNK_ENV_STEPS = 3000  # the default preset's chunk: 250 vector steps of 12 envs


def steady_rate(records: list[dict]) -> float:
    """Env steps/s of one lane between its second and its last chunk's records."""
    lane0 = [r for r in records if r.get("lane", 0) == 0]
    first, last = lane0[1], lane0[-1]
    return (last["env_step"] - first["env_step"]) / (last["wall_time"] - first["wall_time"])


def measure(lanes: int, chunks: int) -> dict:
    """One fresh run of `lanes` seeds: its wall time and steady env steps/s per lane."""
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "run")
        cmd = [
            sys.executable, "-m", "jaxrl_hb.run", "--algo", "ddpg", "--env", "hopper",
            "--seeds", str(lanes), "--total-steps", str(chunks * CHUNK_ENV_STEPS),
            "--learning-starts", str(CHUNK_ENV_STEPS), "--eval-episodes", "1",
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
    return {"lanes": lanes, "wall_s": round(wall, 1), "env_steps_per_s_per_lane": per_lane}


def main() -> None:
    parser = OneLineParser(description=__doc__.splitlines()[0])
    parser.add_argument("--lanes", type=int, nargs="+", default=[1, 8, 64])
    parser.add_argument("--chunks", type=int, default=5, help="chunks per run (>= 3)")
    args = parser.parse_args()
    if args.chunks < 3:
        parser.error(f"--chunks={args.chunks}: needs >= 3 (one warm-up, one compile, one timed)")
    rows = []
    for lanes in args.lanes:
        row = measure(lanes, args.chunks)
        row["env_steps_per_s"] = row["env_steps_per_s_per_lane"] * lanes
        rows.append(row)
        base = rows[0]["env_steps_per_s"]
        print(
            f"{lanes:>3} lanes: {row['env_steps_per_s_per_lane']:8.1f} env steps/s per lane, "
            f"{row['env_steps_per_s']:9.1f} in all ({row['env_steps_per_s'] / base:.2f}x "
            f"{rows[0]['lanes']} lane{'s' if rows[0]['lanes'] > 1 else ''}); "
            f"process wall {row['wall_s']:.0f} s",
            flush=True,
        )
    import jax

    write_result(f"lane_throughput_{jax.default_backend()}", {"rows": rows})


if __name__ == "__main__":
    main()
