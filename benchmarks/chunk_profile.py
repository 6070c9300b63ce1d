"""Where a DQN learn chunk's time goes: the XLA ops of `python -m jaxrl_hb.run`'s runtime.

Builds the runtime of a DQN run from `python -m jaxrl_hb.run`'s own flags (any flag not
listed below, e.g. `--batch-size 16`; `--algo dqn` is implied), runs it past
`learning_starts`, compiles the learn chunk, then traces `--chunks` learn chunks with
`jax.profiler`. Each op event of the trace (an XLA CPU thunk, the host callback) is
matched to its instruction in the chunk's optimized HLO, which XLA dumps for this, and
the times are summed by what the op is: its kind, output shape and the jax operations
fused into it, e.g. `ynn f32[16,20,20,32] [conv_general_dilated]` (the first conv's
output at batch 16). Prints the traced agent steps/s and, per op, ms per agent step and
its share of all op time (ops run concurrently on the cores, so the shares are of the
ops' total, not of the wall time).

    python benchmarks/chunk_profile.py [--chunks 20] [--top 30] [--name chunk_profile]
        [run flags: --preset default --batch-size 16 --train-updates 2 --reset-every 40000]
"""

import collections
import glob
import gzip
import json
import os
import re
import shutil
import sys
import tempfile
import time

if __name__ == "__main__":
    # XLA writes the optimized HLO of every module it compiles here, to name the traced
    # ops. Set before jax is imported: XLA reads its flags once, when its backend starts.
    DUMP_DIR = tempfile.mkdtemp(prefix="chunk_profile_hlo_")
    os.environ["XLA_FLAGS"] = (
        os.environ.get("XLA_FLAGS", "") + f" --xla_dump_to={DUMP_DIR} --xla_dump_hlo_as_text"
    )

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import jax  # noqa: E402

from benchmarks.common import dqn_lane_config, warmed_dqn_runtime, write_result  # noqa: E402
from jaxrl_hb.core.errors import ConfigError, OneLineParser  # noqa: E402

INSTRUCTION = re.compile(r"^\s*(?:ROOT )?%([\w.\-]+) = (\S+) ([\w\-]+)\(")
COMPUTATION = re.compile(r"^(?:ENTRY )?%([\w.\-]+) .*\{$")


def parse_hlo(text: str) -> tuple[dict, dict]:
    """Optimized HLO text -> ({instruction: (shape, opcode, line)}, {computation: lines})."""
    computations, instructions, current = {}, {}, None
    for line in text.splitlines():
        head = COMPUTATION.match(line)
        if head:
            current = computations.setdefault(head.group(1), [])
            continue
        match = INSTRUCTION.match(line)
        if match and current is not None:
            current.append(line)
            instructions[match.group(1)] = (match.group(2), match.group(3), line)
    return instructions, computations


def jax_ops(line: str, computations: dict) -> list[str]:
    """The jax operations behind an instruction: the last part of each op_name in its
    metadata and in the computation it calls (a fusion's body), in order, once each."""
    lines = [line]
    called = re.search(r"calls=%([\w.\-]+)", line)
    if called:
        lines = computations.get(called.group(1), []) + lines
    names = [n.split("/")[-1] for text in lines for n in re.findall(r'op_name="([^"]+)"', text)]
    return list(dict.fromkeys(n for n in names if not n.startswith("state.")))


def op_signature(op: str, instructions: dict, computations: dict) -> str:
    """'ynn_fusion.12' -> 'ynn f32[16,20,20,32] [conv_general_dilated]'."""
    kind = re.sub(r"(\.\d+)+$", "", op).removesuffix("_fusion")
    if op not in instructions:
        return kind
    shape, _, line = instructions[op]
    shape = re.sub(r"\{[^}]*\}", "", shape)  # drop the layout
    return f"{kind} {shape} [{', '.join(jax_ops(line, computations))}]"


def op_times(trace_path: str) -> tuple[dict, float]:
    """({(module, op): seconds}, seconds from the first traced call's start to the last's
    end) from a perfetto trace."""
    with gzip.open(trace_path) as f:
        events = [e for e in json.load(f)["traceEvents"] if e.get("ph") == "X" and "dur" in e]
    calls = [e for e in events if e["name"].startswith("PjitFunction")]
    span = (max(e["ts"] + e["dur"] for e in calls) - min(e["ts"] for e in calls)) / 1e6
    totals = collections.Counter()
    for e in events:
        args = e.get("args", {})
        if "hlo_op" in args:
            totals[(args["hlo_module"], args["hlo_op"])] += e["dur"] / 1e6
    return dict(totals), span


def by_signature(totals: dict, hlo_text: str, module: str) -> dict:
    """{signature: (seconds, instances)} of one module's ops."""
    instructions, computations = parse_hlo(hlo_text)
    out = collections.defaultdict(lambda: [0.0, 0])
    for (name, op), seconds in totals.items():
        if name == module:
            entry = out[op_signature(op, instructions, computations)]
            entry[0] += seconds
            entry[1] += 1
    return {k: tuple(v) for k, v in out.items()}


def module_text(dump_dir: str, module: str) -> str:
    """The largest optimized-HLO dump of that module name (the learn chunk: the
    collect-only chunk compiles under the same name, without updates)."""
    paths = glob.glob(os.path.join(dump_dir, f"*.{module}.cpu_after_optimizations.txt"))
    if not paths:
        raise SystemExit(f"no optimized HLO of {module} in {dump_dir}")
    with open(max(paths, key=os.path.getsize)) as f:
        return f.read()


def main():
    parser = OneLineParser(description=__doc__.splitlines()[0])
    parser.add_argument("--chunks", type=int, default=20, help="learn chunks traced")
    parser.add_argument("--top", type=int, default=30, help="op signatures printed")
    parser.add_argument("--name", default="chunk_profile", help="results file name")
    args, flags = parser.parse_known_args()
    if args.chunks < 1:
        parser.error(f"--chunks {args.chunks} is invalid: must be a positive integer")
    try:
        config, overrides = dqn_lane_config(flags)
    except ConfigError as error:
        parser.error(str(error))

    chunk_steps = config.env_steps_per_chunk
    start = time.perf_counter()
    runtime, state, hparams = warmed_dqn_runtime(config, learn_chunks=2)
    print(f"warm-up and compiles: {time.perf_counter() - start:.0f} s", flush=True)

    with tempfile.TemporaryDirectory() as trace_dir:
        with jax.profiler.trace(trace_dir, create_perfetto_trace=True):
            for _ in range(args.chunks):
                state, metrics = runtime.run_chunk(state, hparams)
            jax.block_until_ready(metrics)
        trace = glob.glob(os.path.join(trace_dir, "**", "*.trace.json.gz"), recursive=True)[0]
        totals, span = op_times(trace)
    runtime.close()

    per_module = collections.Counter()
    for (module, _), seconds in totals.items():
        per_module[module] += seconds
    module = per_module.most_common(1)[0][0]
    rows = by_signature(totals, module_text(DUMP_DIR, module), module)
    shutil.rmtree(DUMP_DIR, ignore_errors=True)
    op_total = sum(seconds for seconds, _ in rows.values())
    steps = args.chunks * chunk_steps
    print(
        f"{args.chunks} learn chunks, {steps} agent steps in {span:.2f} s: "
        f"{steps / span:.1f} agent steps/s, {1e3 * span / steps:.1f} ms per agent step; "
        f"ops of {module}: {1e3 * op_total / steps:.1f} ms per agent step"
    )
    print(f"{'ms/agent step':>13} {'share':>6} {'ops':>4}  op (kind, output, jax operations)")
    ranked = sorted(rows.items(), key=lambda kv: -kv[1][0])
    for signature, (seconds, count) in ranked[: args.top]:
        share = seconds / op_total
        print(f"{1e3 * seconds / steps:13.2f} {share:6.1%} {count:4d}  {signature[:150]}")
    write_result(
        args.name,
        {
            "preset": config.preset,
            "overrides": overrides,
            "chunks": args.chunks,
            "agent_steps": steps,
            "traced_s": span,
            "agent_steps_per_s": steps / span,
            "ops_ms_per_agent_step": 1e3 * op_total / steps,
            "ms_per_agent_step": {k: 1e3 * s / steps for k, (s, _) in ranked},
        },
    )


if __name__ == "__main__":
    main()
