"""DQN runs side by side, one process pinned to each core, against one process on all cores.

XLA's CPU runtime keeps the two cores of a DQN learn chunk busy only part of the time
(its ops summed to 1.46x the chunk's wall time at batch 16, `chunk_profile.py`), so
seeds run as separate processes, each pinned to its own core with XLA single-threaded,
may learn more agent steps per second in all than one process on both cores. Both sides
time the real training runtime (`benchmarks.dqn_throughput.ours_rate`: ALE envs through
the host callback, frame replay, updates) of one run's flags, after its learn chunk is
compiled. The pinned workers start timing together (each waits for all to be warm) and
take their repeats at the same time, once with XLA single-threaded and once with its
default threads (two pools sharing each core). Prints each side's agent steps/s and the
ratio of the pinned processes' total to the one process's rate.

    python benchmarks/side_by_side.py [--chunks 25] [--repeats 5] [--rounds 1] [--processes N]
        [run flags: --batch-size 16 --train-updates 2 --reset-every 40000]
"""

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

# One thread per pinned worker: XLA's CPU client reads this when jax starts.
SINGLE_THREAD_XLA = "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
# The pinned sides: (label, whether each worker's XLA is single-threaded).
PINNED_SIDES = (("XLA single-threaded", True), ("XLA's default threads", False))


def worker_command(ready_dir: str, processes: int, args, flags) -> list[str]:
    """argv of one timing worker of a side of `processes` workers."""
    command = [sys.executable, os.path.abspath(__file__), "--worker", "--ready-dir", ready_dir]
    command += ["--chunks", str(args.chunks), "--repeats", str(args.repeats)]
    return command + ["--processes", str(processes), *flags]


def side_summary(one: list[float], pinned: list[list[float]]) -> dict:
    """Medians of agent steps/s: one process's, each pinned process's, their sum and the
    ratio of that sum to the one process's rate."""
    each = [statistics.median(rates) for rates in pinned]
    one_rate = statistics.median(one)
    return {
        "one_process": one_rate,
        "pinned_each": each,
        "pinned_total": sum(each),
        "ratio": sum(each) / one_rate,
    }


def summary_line(label: str, summary: dict) -> str:
    """'label: 13.9 + 13.6 = 27.5 agent steps/s, 1.25x one process (22.0)'."""
    each = " + ".join(f"{r:.1f}" for r in summary["pinned_each"])
    return (
        f"{label}: {each} = {summary['pinned_total']:.1f} agent steps/s, "
        f"{summary['ratio']:.2f}x one process ({summary['one_process']:.1f})"
    )


def run_workers(
    command: list[str], cores: list[int] | None, single_thread: bool = True
) -> list[list[float]]:
    """Start one worker per core at once, each pinned there, with XLA single-threaded
    unless single_thread is False (cores None: one worker on every core, XLA's own
    threads); each prints its rates as a JSON line."""

    def start(core):
        if core is None:
            return subprocess.Popen(command, stdout=subprocess.PIPE, text=True)
        env = dict(os.environ)
        if single_thread:
            env["XLA_FLAGS"] = (env.get("XLA_FLAGS", "") + " " + SINGLE_THREAD_XLA).strip()
        return subprocess.Popen(
            command,
            stdout=subprocess.PIPE,
            text=True,
            env=env,
            # Pinned before the interpreter starts, so XLA sizes its pools for one core.
            preexec_fn=lambda: os.sched_setaffinity(0, {core}),
        )

    procs = [start(core) for core in (cores or [None])]
    out = []
    for proc in procs:
        stdout, _ = proc.communicate()
        if proc.returncode != 0:
            raise SystemExit(f"error: a timing worker exited with status {proc.returncode}")
        out.append(json.loads(stdout.strip().splitlines()[-1]))
    return out


def time_chunks(args, flags) -> list[float]:
    """One worker: agent steps/s of `args.repeats` timed blocks of `args.chunks` chunks."""
    sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    from benchmarks.common import dqn_lane_config
    from benchmarks.dqn_throughput import ours_rate

    config, _ = dqn_lane_config(flags)
    measure, close = ours_rate(config, args.chunks)
    # Wait until every worker of this side is warm, so that all time the same stretch.
    open(os.path.join(args.ready_dir, f"ready-{os.getpid()}"), "w").close()
    while len(os.listdir(args.ready_dir)) < args.processes:
        time.sleep(0.2)
    cores = ",".join(map(str, sorted(os.sched_getaffinity(0))))
    rates = []
    for _ in range(args.repeats):
        rates.append(measure())
        print(f"cores {cores}: {rates[-1]:.1f} agent steps/s", file=sys.stderr, flush=True)
    close()
    return rates


def main() -> int:
    sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    from jaxrl_hb.core.errors import ConfigError, OneLineParser

    parser = OneLineParser(description=__doc__.splitlines()[0])
    parser.add_argument("--chunks", type=int, default=25, help="learn chunks per timed repeat")
    parser.add_argument("--repeats", type=int, default=5, help="timed repeats per worker")
    parser.add_argument("--rounds", type=int, default=1, help="times the sides are taken in turn")
    parser.add_argument("--processes", type=int, default=None, help="pinned (default: cores)")
    parser.add_argument("--name", default="side_by_side", help="results/<name>.json")
    parser.add_argument("--worker", action="store_true", help="internal: one timing process")
    parser.add_argument("--ready-dir", default=None, help="internal: the workers' barrier")
    args, flags = parser.parse_known_args()
    cores = sorted(os.sched_getaffinity(0))
    processes = args.processes or len(cores)
    for name in ("chunks", "repeats", "rounds"):
        if getattr(args, name) < 1:
            parser.error(f"--{name} {getattr(args, name)} is invalid: must be a positive integer")
    # A worker is pinned to one core and counts its side's workers, not its own cores.
    if not args.worker and not 1 <= processes <= len(cores):
        parser.error(f"--processes {processes} is invalid: must be 1..{len(cores)} (the cores)")
    if args.worker:
        print(json.dumps(time_chunks(args, flags)))
        return 0
    from benchmarks.common import dqn_lane_config

    try:
        dqn_lane_config(flags)  # a bad flag fails here, before any worker compiles
    except ConfigError as error:
        parser.error(str(error))

    one, sides = [], {label: [[] for _ in range(processes)] for label, _ in PINNED_SIDES}
    # Rounds take the sides in turn, so a drift of the machine's speed reaches all of them.
    for round_ in range(args.rounds):
        with tempfile.TemporaryDirectory() as ready:
            print(f"round {round_}: one process on all cores ...", flush=True)
            one += run_workers(worker_command(ready, 1, args, flags), None)[0]
        for label, single_thread in PINNED_SIDES:
            with tempfile.TemporaryDirectory() as ready:
                print(f"round {round_}: {processes} pinned, {label} ...", flush=True)
                command = worker_command(ready, processes, args, flags)
                rates = run_workers(command, cores[:processes], single_thread)
                for pooled, new in zip(sides[label], rates, strict=True):
                    pooled += new
    print(f"one process on {len(cores)} cores: {statistics.median(one):.1f} agent steps/s")
    summaries = {}
    for label, pinned in sides.items():
        summaries[label] = side_summary(one, pinned)
        print(summary_line(f"{processes} pinned processes, {label}", summaries[label]))
    from benchmarks.common import write_result

    write_result(
        args.name,
        {"flags": flags, "rates_one": one, "rates_pinned": sides, "summaries": summaries},
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
