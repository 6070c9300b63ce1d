"""`python -m jaxrl_hb.export RUN_DIR OUT [--step N] [--lane L] [--force]`: one lane of one
checkpoint as a parameters-only policy (`store.policy_file`) that loads anywhere with
`jaxrl_hb.load_policy(OUT)`, without the run directory or orbax."""

import json
import os
import subprocess
import sys

from jaxrl_hb.core.errors import EXIT_BAD_INPUT, ConfigError, OneLineParser


def parse_args(argv):
    parser = OneLineParser(
        prog="python -m jaxrl_hb.export",
        description="Export one lane of a run's checkpoint as a policy file and manifest.",
    )
    parser.add_argument("run_dir", help="a run directory written by `python -m jaxrl_hb.run`")
    parser.add_argument("out", help="folder to write policy.msgpack and manifest.json into")
    parser.add_argument("--step", type=int, help="checkpoint env step (default: the latest)")
    parser.add_argument("--lane", type=int, default=0, help="lane of a sweep (default 0)")
    parser.add_argument(
        "--float16",
        action="store_true",
        help="store the float32 weights as float16: half the file; the policy still "
        "computes in float32 (upcast on load)",
    )
    parser.add_argument(
        "--force", action="store_true", help="replace the policy that OUT already holds"
    )
    return parser.parse_args(argv)


def code_version() -> dict:
    """The package version and, where the package sits in a git checkout, its commit."""
    import jaxrl_hb

    root = os.path.dirname(os.path.dirname(os.path.abspath(jaxrl_hb.__file__)))
    try:
        commit = subprocess.run(
            ["git", "-C", root, "rev-parse", "HEAD"], capture_output=True, text=True, timeout=10
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        commit = ""
    return {"jaxrl_hb": jaxrl_hb.__version__, "commit": commit or None}


def recorded_path(path: str) -> str:
    """`path` as a manifest records it: relative to the working directory when it lies
    under it (a repository's own runs stay readable on any clone), else absolute."""
    absolute = os.path.abspath(path)
    relative = os.path.relpath(absolute)
    outside = relative == os.pardir or relative.startswith(os.pardir + os.sep)
    return absolute if outside else relative


def measured_return(run_dir: str, step: int, lane: int) -> dict | None:
    """What the run measured of this lane at `step`: its final evaluation (eval.json)
    if `step` is the run's end, else the periodic evaluation logged at `step`."""
    from jaxrl_hb.store import rundir
    from jaxrl_hb.store.metrics import read_metrics, stored_path

    eval_path = os.path.join(run_dir, rundir.EVAL_FILE)
    if os.path.isfile(eval_path):
        with open(eval_path) as f:
            final = json.load(f)
        if final.get("env_steps") == step:
            returns = final["lanes"][lane]["returns"]
            return {"mean": sum(returns) / len(returns), "episodes": len(returns),
                    "source": rundir.EVAL_FILE}  # fmt: skip
    metrics = stored_path(os.path.join(run_dir, rundir.METRICS_FILE))
    if os.path.exists(metrics):
        for record in read_metrics(metrics):
            if record.get("env_step") == step and record.get("lane", 0) == lane:
                if record.get("eval_return") is not None:
                    return {"mean": record["eval_return"], "source": "metrics.jsonl eval_return"}
    return None


def check_export_out(out: str, force: bool) -> None:
    """Refuse (one line) an `out` that is a file, cannot be written, or already holds a
    policy that `force` does not allow to replace; before any checkpoint is read."""
    from jaxrl_hb.store import policy_file, rundir

    if os.path.exists(out) and not os.path.isdir(out):
        raise ConfigError(f"out={out!r} is a file: must be a folder or a new path")
    if not force and policy_file.is_policy(out):
        raise ConfigError(
            f"out={out!r} already holds a policy: pass --force to replace it or choose a new out"
        )
    rundir.check_writable(out)


def export(
    run_dir: str,
    out: str,
    step: int | None = None,
    lane: int = 0,
    float16: bool = False,
    force: bool = False,
) -> str:
    """Write the policy of `lane` at checkpoint `step` (default: the latest) under `out`;
    return the manifest's path. float16: float32 leaves are stored as float16 (the
    manifest's `weights_dtype` says so, and loading upcasts them). force: replace a
    policy already in `out`."""
    from jaxrl_hb.launch import policy
    from jaxrl_hb.launch.config import to_json_dict
    from jaxrl_hb.store import policy_file

    source = policy.run_source(run_dir, lane, step)
    check_export_out(out, force)
    agent, state = policy.load_from_run(source)
    spec = policy.make_spec(source.lane_config, source.step)
    leaves = policy.greedy_leaves(agent, state, spec)
    if float16:
        leaves = {path: policy_file.to_float16(x) for path, x in leaves.items()}
    manifest = {
        "spec": spec.to_json(),
        "config": to_json_dict(source.lane_config),
        "code": code_version(),
        "source": {"run_dir": recorded_path(run_dir), "lane": lane, "step": source.step},
        "measured_return": measured_return(run_dir, source.step, lane),
        "leaves": {path: [str(x.dtype), list(x.shape)] for path, x in leaves.items()},
        "weights_dtype": "float16" if float16 else "float32",
    }
    _, manifest_path = policy_file.write(out, leaves, manifest)
    return manifest_path


def main(argv=None) -> int:
    args = parse_args(argv)
    try:
        path = export(args.run_dir, args.out, args.step, args.lane, args.float16, args.force)
    except ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as err:
        print(f"error: out={args.out!r} cannot be written ({err.strerror})", file=sys.stderr)
        return EXIT_BAD_INPUT
    print(f"wrote {path}")
    return 0
