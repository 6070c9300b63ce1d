"""Shared helpers for benchmarks: timing medians, hardware line, result files, the
`PRESET:field=value;...` variant syntax, and one DQN lane's runtime built from the run's
flags and warmed past learning_starts."""

import json
import os
import platform
import statistics
import time

RESULTS_DIR = os.path.join(os.path.dirname(__file__), "results")


# The vector extensions that set XLA:CPU's speed, as /proc/cpuinfo flags and as named in
# the hardware line, narrowest first. Two CPUs of one model name can differ here (an AMD
# EPYC with AVX2 only runs the DQN update about 2x slower than one with AVX-512).
VECTOR_EXTENSIONS = (
    ("avx2", "AVX2"),
    ("avx512f", "AVX-512"),
    ("avx512_bf16", "AVX512-BF16"),
    ("amx_bf16", "AMX-BF16"),
)


def describe_cpu(cpuinfo: str) -> str | None:
    """'<model name> (family F; <extensions>)' from the text of /proc/cpuinfo, naming the
    `VECTOR_EXTENSIONS` the first processor has; None when it names no model."""
    fields = {}
    for line in cpuinfo.splitlines():
        key, sep, value = line.partition(":")
        if not sep:
            if fields:  # a blank line ends the first processor's block
                break
            continue
        fields.setdefault(key.strip(), value.strip())
    if "model name" not in fields:
        return None
    flags = set(fields.get("flags", "").split())
    extensions = [name for flag, name in VECTOR_EXTENSIONS if flag in flags]
    details = [f"family {fields['cpu family']}"] if "cpu family" in fields else []
    details.append(", ".join(extensions) or "no AVX2")
    return f"{fields['model name']} ({'; '.join(details)})"


def hardware() -> str:
    """'<cpu>, N cores, jax X on <platform>': what a result was measured on."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = describe_cpu(f.read()) or cpu
    except OSError:
        pass
    import jax

    return f"{cpu}, {os.cpu_count()} cores, jax {jax.__version__} on {jax.devices()[0].platform}"


def median_rate(fn, work: float, repeats: int) -> tuple[float, list[float]]:
    """Run fn() `repeats` times; return the median of work / seconds and all rates."""
    rates = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        rates.append(work / (time.perf_counter() - start))
    return statistics.median(rates), rates


def split_variant(spec: str, flag: str) -> tuple[str, list[tuple[str, str]]]:
    """ "PRESET[:field=value;...]" -> (preset, [(field, value), ...]), values as written:
    the syntax of the benchmarks' variant flags. ValueError naming `flag`, the entry and
    its malformed item.

    >>> split_variant("default:update_ratio=2;batch_size=128", "--presets")
    ('default', [('update_ratio', '2'), ('batch_size', '128')])
    """
    preset, _, settings = spec.partition(":")
    pairs = []
    for item in filter(None, settings.split(";")):
        field, sep, value = item.partition("=")
        if not sep or not field or not value:
            raise ValueError(f"{flag} {spec!r}: {item!r} is not field=value")
        pairs.append((field, value))
    return preset, pairs


def variant_complaint(spec: str, flag: str, presets, fields) -> str | None:
    """The one-line complaint about a DDPG variant entry given to `flag`, or None if it
    names one of `presets` and only settings in `fields` (a setting may be spelled with
    '-' for '_', as the run's flags spell it)."""
    try:
        preset, pairs = split_variant(spec, flag)
    except ValueError as e:
        return str(e)
    if preset not in presets:
        return f"{flag} {spec!r}: {preset!r} is not a DDPG preset (one of {sorted(presets)})"
    unknown = [name for name, _ in pairs if name.replace("-", "_") not in fields]
    if unknown:
        return f"{flag} {spec!r}: {unknown[0]!r} is not a DDPG setting"
    return None


def write_result(name: str, data: dict) -> str:
    """Write results/<name>.json with the command line, hardware and JAX backend added."""
    import sys

    import jax

    data = {
        "command": "python " + " ".join(sys.argv),
        "hardware": hardware(),
        "backend": jax.default_backend(),
        # XLA's flags change what is timed (threads, oneDNN), so a result keeps them.
        **({"xla_flags": os.environ["XLA_FLAGS"]} if os.environ.get("XLA_FLAGS") else {}),
        **data,
    }
    os.makedirs(RESULTS_DIR, exist_ok=True)
    path = os.path.join(RESULTS_DIR, f"{name}.json")
    with open(path, "w") as f:
        json.dump(data, f, indent=2)
    return path


def warmed_dqn_runtime(config, lane_configs=None, learn_chunks: int = 1):
    """`python -m jaxrl_hb.run`'s DQN runtime stepped until `learn_chunks` chunks past
    `learning_starts`: the learn chunk is compiled and every later chunk learns.

    Returns (runtime, state, hparams); the state has a leading [lanes] axis, one lane per
    entry of lane_configs (default: [config]). Call runtime.close() when done.
    """
    import jax

    from jaxrl_hb.algos.dqn import recipe
    from jaxrl_hb.launch.config import stack_lanes

    lane_configs = lane_configs or [config]
    runtime = recipe.build_runtime(config, lane_configs)
    hparams = stack_lanes(lane_configs)
    state = runtime.init(jax.random.split(jax.random.key(0), len(lane_configs)), hparams)
    until = config.learning_starts + learn_chunks * config.env_steps_per_chunk
    while int(state.env_steps[0]) < until:
        state, _ = runtime.run_chunk(state, hparams)
    return runtime, jax.block_until_ready(state), hparams


def dqn_lane_config(flags: list[str]):
    """(config, overrides) of a one-lane DQN run from `python -m jaxrl_hb.run`'s flags
    (`--algo dqn` added when absent), for the benchmarks that time one lane's learn
    chunk; ConfigError on a bad flag, another --algo, --resume or a sweep."""
    from jaxrl_hb.core.errors import ConfigError
    from jaxrl_hb.launch.cli import parse_args
    from jaxrl_hb.launch.config import validate

    flags = flags if "--algo" in flags else ["--algo", "dqn", *flags]
    config, resume, overrides = parse_args(flags)
    if resume is not None:
        raise ConfigError(f"resume={resume!r} is invalid here: a fresh run is timed")
    if config.algo != "dqn":
        raise ConfigError(f"algo={config.algo!r} is invalid: the learn chunk timed is DQN's")
    if config.sweep or config.seeds != 1:
        raise ConfigError("a sweep is invalid here: one lane's learn chunk is timed")
    return validate(config), overrides
