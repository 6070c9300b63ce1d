"""Typed run configuration: one frozen dataclass whose fields document themselves.

`RunConfig` is the fields every run has (`RunSettings`) plus each registered algorithm's
own (`algos/<name>/config.py`), so config.json holds one flat record and the CLI is
generated from the fields' `metadata["help"]`. Presets and algorithm checks come from
the registry. `validate` rejects bad input with one line naming the field, the value
and what is allowed, before anything is compiled or allocated. `to_hparams` turns a
config into its algorithm's sweepable hyperparameters (array leaves); the rest are
static settings.
"""

import dataclasses
import itertools
from dataclasses import dataclass

import jax
import jax.numpy as jnp

from jaxrl_hb.algos import ALGOS
from jaxrl_hb.core.errors import ConfigError
from jaxrl_hb.core.fields import flag, hparam_names, hparams_from, reject, setting

# Each algorithm with the env it trains on.
ENV_OF = {name: algorithm.env for name, algorithm in ALGOS.items()}
ALGO_NAMES = tuple(ALGOS)
DEFAULT_ALGO = ALGO_NAMES[0]
# Fields that may take a comma list on the CLI: every algorithm's HParams fields.
SWEEPABLE_OF = {name: hparam_names(algorithm.hparams) for name, algorithm in ALGOS.items()}
SWEEPABLE = tuple(dict.fromkeys(n for names in SWEEPABLE_OF.values() for n in names))
PRESET_NAMES = {name: sorted(algorithm.presets) for name, algorithm in ALGOS.items()}
# Which algorithm owns each field that only one of them reads (the rest are shared).
OWNER = {
    f.name: name
    for name, algorithm in ALGOS.items()
    for f in dataclasses.fields(algorithm.settings)
}


@dataclass(frozen=True)
class RunSettings:
    """The fields every run has, whatever the algorithm."""

    algo: str = setting(DEFAULT_ALGO, f"algorithm, one of {ALGO_NAMES}")
    env: str = setting("", f"environment, the algorithm's: {ENV_OF}")
    preset: str = setting("default", f"hyperparameter preset of the --algo: {PRESET_NAMES}")
    total_steps: int = setting(150_000, "env steps to train for, summed over parallel envs")
    seed: int = setting(0, "PRNG seed of the run (network init, noise, env resets)")
    out: str = setting("", "run directory (default: runs/<algo>-<env>-<preset>-seed<seed>)")
    force: bool = setting(False, "overwrite an existing run directory")
    # -- learning hyperparameters every algorithm has (sweepable leaves) -------------
    gamma: float = setting(0.99, "discount factor, in (0, 1]")
    learning_starts: int = setting(10_000, "env steps of uniform random actions before learning")
    # -- static settings (shapes and loop lengths) -----------------------------------
    batch_size: int = setting(256, "minibatch size per gradient update")
    memory_size: int = setting(1_000_000, "replay memory capacity, in transitions")
    num_envs: int = setting(16, "parallel envs stepped together")
    periods_per_chunk: int = setting(
        250,
        "train periods per jitted chunk (the host logs and checkpoints between chunks); a "
        "period is the env steps of one round of updates: one vector step if every step learns",
    )
    eval_episodes: int = setting(10, "greedy episodes in the final evaluation")
    eval_every: int = setting(0, "also run the greedy evaluation every N chunks (0: only at end)")
    checkpoint_every: int = setting(20, "save an orbax checkpoint every N chunks (and at the end)")
    video_every: int = setting(
        0, "record a greedy episode of lane 0 to videos/ every N chunks and at the end (0: off)"
    )
    distributed: bool = setting(
        False, "join a multi-host run via jax.distributed (same command on every host; README)"
    )
    # -- sweeps: every lane trains in one vmapped program ----------------------------
    seeds: int = setting(1, "number of seeds per grid point: seed, seed+1, ... (lanes of one vmap)")
    sweep: tuple = setting((), "grid of swept fields, set by giving a sweepable flag a comma list")

    def __post_init__(self):
        # No env given: the algorithm's own (an unknown algo is reported by `validate`).
        if not self.env and self.algo in ENV_OF:
            object.__setattr__(self, "env", ENV_OF[self.algo])

    @property
    def env_steps_per_chunk(self) -> int:
        """Env steps of one lane in one jitted chunk (the algorithm's loop shape)."""
        return ALGOS[self.algo].env_steps_per_chunk(self)

    @property
    def num_chunks(self) -> int:
        return -(-self.total_steps // self.env_steps_per_chunk)


# Shared fields first, then each algorithm's in registry order (a dataclass collects
# fields from the last base of its MRO to the first).
RunConfig = dataclasses.make_dataclass(
    "RunConfig",
    [],
    bases=(*reversed([algorithm.settings for algorithm in ALGOS.values()]), RunSettings),
    frozen=True,
    namespace={"__module__": __name__},
)
RunConfig.__doc__ = "A full run config: `RunSettings` plus every algorithm's own settings."
PRESETS = {name: algorithm.presets for name, algorithm in ALGOS.items()}


def from_preset(preset: str, **overrides) -> RunConfig:
    """A config from a preset of the (overridden) algo, user overrides on top (they win)."""
    algo = overrides.get("algo", DEFAULT_ALGO)
    if algo not in PRESETS:
        raise ConfigError(f"algo={algo!r} is invalid: must be one of {ALGO_NAMES}")
    if preset not in PRESETS[algo]:
        raise ConfigError(f"preset={preset!r} is invalid: must be one of {sorted(PRESETS[algo])}")
    values = {"env": ENV_OF[algo], **PRESETS[algo][preset], **overrides, "preset": preset}
    return RunConfig(**values)


def foreign_fields(algo: str, names) -> list[str]:
    """The fields among `names` that belong to an algorithm other than `algo`."""
    return [name for name in names if OWNER.get(name, algo) != algo]


def validate(config: RunConfig) -> RunConfig:
    """Raise ConfigError naming the first bad field; return the config unchanged if fine."""
    if config.algo not in ALGOS:
        reject(config, "algo", f"one of {ALGO_NAMES}")
    if config.env != ENV_OF[config.algo]:
        reject(config, "env", f"{ENV_OF[config.algo]!r} for --algo {config.algo} (pairs: {ENV_OF})")
    if config.preset not in PRESETS[config.algo]:
        reject(config, "preset", f"one of {sorted(PRESETS[config.algo])}")
    for name in (
        "total_steps",
        "batch_size",
        "memory_size",
        "num_envs",
        "periods_per_chunk",
        "eval_episodes",
        "checkpoint_every",
        "seeds",
    ):
        if getattr(config, name) < 1:
            reject(config, name, "a positive integer")
    for name in ("eval_every", "video_every"):
        if getattr(config, name) < 0:
            reject(config, name, "0 (off) or a positive number of chunks")
    if config.seed < 0:
        reject(config, "seed", "a non-negative integer")
    if not 0.0 < config.gamma <= 1.0:
        reject(config, "gamma", "in (0, 1]")
    if config.batch_size > config.memory_size:
        reject(config, "batch_size", f"<= memory-size ({config.memory_size})")
    if config.num_envs > config.memory_size:
        reject(config, "num_envs", f"<= memory-size ({config.memory_size})")
    if config.learning_starts < config.batch_size:
        reject(
            config,
            "learning_starts",
            f">= batch-size ({config.batch_size}) so the first batch is full",
        )
    ALGOS[config.algo].validate(config)
    return config


def lanes(config: RunConfig) -> list[RunConfig]:
    """One scalar config per lane: the grid of `sweep` values times `seeds` seeds.

    Lane order: grid points in the order given (last field fastest), seeds innermost.
    """
    names = [name for name, _ in config.sweep]
    grids = itertools.product(*[values for _, values in config.sweep])
    return [
        dataclasses.replace(
            config, **dict(zip(names, point)), seed=config.seed + s, seeds=1, sweep=()
        )
        for point in grids
        for s in range(config.seeds)
    ]


def validate_sweep(config: RunConfig) -> list[RunConfig]:
    """Validate the sweep spec and every lane; return the lanes."""
    allowed = SWEEPABLE_OF[config.algo]
    for name, values in config.sweep:
        if name not in allowed:
            raise ConfigError(
                f"{name} cannot be swept with --algo {config.algo}: only {', '.join(allowed)} can"
            )
        if len(values) == 0:
            raise ConfigError(f"{name} sweep has no values")
    lane_configs = lanes(config)
    for lane in lane_configs:
        validate(lane)
    return lane_configs


def allocation(config: RunConfig) -> RunConfig:
    """The static config every lane shares: replay allocated at the largest memory size."""
    lane_configs = lanes(config)
    return dataclasses.replace(
        lane_configs[0], memory_size=max(c.memory_size for c in lane_configs)
    )


def lane_values(lane: RunConfig, config: RunConfig) -> dict:
    """What distinguishes a lane: its seed and its value of every swept field."""
    return {"seed": lane.seed, **{name: getattr(lane, name) for name, _ in config.sweep}}


def to_hparams(config: RunConfig):
    """The sweepable part of a config: its algorithm's HParams as float32/int32 leaves."""
    return hparams_from(ALGOS[config.algo].hparams, config)


def stack_lanes(lane_configs: list[RunConfig]):
    """Per-lane hparams stacked into [lanes] leaves."""
    return jax.tree.map(lambda *x: jnp.stack(x), *[to_hparams(lane) for lane in lane_configs])


def lane_keys(lane_configs: list[RunConfig]) -> tuple[jax.Array, jax.Array]:
    """(train_keys, eval_keys), each [lanes]: both derived from the lane's seed only, so a
    lane trains the same in any sweep and `jaxrl_hb.evaluate` repeats the final eval."""
    keys = [jax.random.split(jax.random.key(lane.seed)) for lane in lane_configs]
    return jnp.stack([k[0] for k in keys]), jnp.stack([k[1] for k in keys])


def to_json_dict(config: RunConfig) -> dict:
    return dataclasses.asdict(config)


def from_json_dict(data: dict) -> RunConfig:
    data = renamed_fields(data)
    known = {f.name for f in dataclasses.fields(RunConfig)}
    unknown = sorted(set(data) - known)
    if unknown:
        raise ConfigError(f"config.json has unknown fields {unknown}")
    return RunConfig(**{k: _tuples(v) for k, v in data.items()})


def load_run_config(path: str, flag: str = "resume") -> RunConfig:
    """The config of an existing run directory, or a one-line ConfigError saying why not.

    flag: the argument that named the directory, for the message.
    """
    from jaxrl_hb.store import rundir

    data = rundir.read_config(path, flag)
    try:
        return from_json_dict(data)
    except TypeError as err:
        raise ConfigError(f"{flag}={path!r}: {rundir.CONFIG_FILE} is corrupt ({err})") from None


def save_run_config(path: str, config: RunConfig) -> None:
    """Write `config` as the run directory's config.json."""

    save_run_config(path, to_json_dict(config))


def renamed_fields(data: dict) -> dict:
    """An older config.json's record under today's field names: a field an algorithm has
    renamed takes its new name in that algorithm's runs and is dropped in the others'
    (where it was only an unused default of the flat record)."""
    data = dict(data)
    for name, algorithm in ALGOS.items():
        for old, new in algorithm.renamed_fields.items():
            if old in data:
                value = data.pop(old)
                if data.get("algo") == name:
                    data[new] = value
    return data


def _tuples(value):
    """JSON lists back to the (nested) tuples the frozen config holds."""
    return tuple(_tuples(v) for v in value) if isinstance(value, list) else value


__all__ = ["ConfigError", "RunConfig", "flag"]
