"""Typed run configuration: one frozen dataclass whose fields document themselves.

Every field carries its help text in `metadata["help"]`; the CLI is generated from it.
`PRESETS[algo]` hold the paper's Tables I (DQN) and II (DDPG) and our tuned defaults;
field defaults are DDPG's, and the DQN presets override what differs. `validate` rejects
bad input with one line naming the field, the value and what is allowed, before
anything is compiled or allocated. `to_hparams` turns a config into the sweepable
hyperparameters of its algorithm (array leaves); the rest are static settings.
"""

import dataclasses
from dataclasses import dataclass, field

import jax.numpy as jnp

from jaxrl_hb.agents.ddpg import DDPGHParams
from jaxrl_hb.agents.dqn import DQNHParams

# How DQN lanes share a computation (compose_dqn.lanes_unrolled): auto picks per backend.
LANE_BATCHING = ("auto", "vmap", "unroll")
# Each algorithm with the env it trains on.
ENV_OF = {"ddpg": "hopper", "dqn": "breakout"}
ALGOS = tuple(ENV_OF)
ENVS = tuple(ENV_OF.values())
# Fields that may take a comma list on the CLI; each value becomes lanes of one vmap.
SWEEPABLE_OF = {
    "ddpg": (
        "gamma",
        "tau",
        "actor_lr",
        "critic_lr",
        "exploration_noise",
        "learning_starts",
        "memory_size",
        "target_noise",
    ),
    "dqn": (
        "gamma",
        "lr",
        "epsilon_end",
        "explore_steps",
        "learning_starts",
        "memory_size",
        "target_update_every",
    ),
}
SWEEPABLE = tuple(dict.fromkeys(n for names in SWEEPABLE_OF.values() for n in names))


class ConfigError(ValueError):
    """Bad user input; its message is one line naming the field, value and what is allowed."""


def _f(default, help: str, **kw):
    return field(default=default, metadata={"help": help, **kw})


@dataclass(frozen=True)
class RunConfig:
    algo: str = _f("ddpg", f"algorithm, one of {ALGOS}")
    env: str = _f("", f"environment, the algorithm's: {ENV_OF}")
    preset: str = _f("default", "hyperparameter preset: 'default' (tuned) or 'paper' (Tables I/II)")
    total_steps: int = _f(150_000, "env steps to train for, summed over parallel envs")
    seed: int = _f(0, "PRNG seed of the run (network init, noise, env resets)")
    out: str = _f("", "run directory (default: runs/<algo>-<env>-<preset>-seed<seed>)")
    force: bool = _f(False, "overwrite an existing run directory")
    # -- learning hyperparameters (sweepable leaves) ---------------------------------
    gamma: float = _f(0.99, "discount factor, in (0, 1]")
    tau: float = _f(0.005, "soft target update rate, in (0, 1]")
    actor_lr: float = _f(3e-4, "actor Adam learning rate, > 0")
    critic_lr: float = _f(3e-4, "critic Adam learning rate, > 0")
    exploration_noise: float = _f(0.1, "std of Gaussian action noise (action units), >= 0")
    learning_starts: int = _f(10_000, "env steps of uniform random actions before learning")
    target_noise: float = _f(0.2, "std of the smoothing noise on target actions (0: DDPG's)")
    target_noise_clip: float = _f(0.5, "the target smoothing noise is clipped to +-this, >= 0")
    policy_delay: int = _f(2, "actor and target updates every N critic updates (1: DDPG's)")
    lr: float = _f(1e-4, "DQN: Adam learning rate, > 0")
    epsilon_start: float = _f(1.0, "DQN: exploration epsilon at step 0, in [0, 1]")
    epsilon_end: float = _f(0.01, "DQN: epsilon after explore-steps, in [0, 1]")
    explore_steps: int = _f(250_000, "DQN: env steps over which epsilon falls linearly")
    target_update_every: int = _f(250, "DQN: gradient updates between target-network copies")
    double_dqn: bool = _f(True, "DQN: double-DQN targets (online argmax, target value)")
    # False by default so that run directories written before this field existed (which
    # played without it) resume unchanged; both DQN presets turn it on.
    fire_on_life_loss: bool = _f(
        False, "DQN: press FIRE on the step after a life is lost (serves the next ball)"
    )
    train_frequency: int = _f(4, "DQN: env steps (summed over envs) per gradient update")
    eval_epsilon: float = _f(0.01, "DQN: epsilon of evaluation games (stops a no-FIRE stall)")
    eval_max_steps: int = _f(27_000, "DQN: cap on agent steps per evaluation game")
    periods_per_chunk: int = _f(8, "DQN: train periods (env steps + 1 update) per chunk")
    chunk_unroll: int = _f(0, "DQN: periods unrolled in the chunk's scan (0: auto per backend)")
    lane_batching: str = _f(
        "auto", "DQN sweeps: lanes as one vmap or unrolled per lane (auto | vmap | unroll)"
    )
    # -- static settings (shapes and loop lengths) -----------------------------------
    batch_size: int = _f(256, "minibatch size per gradient update")
    memory_size: int = _f(1_000_000, "replay memory capacity, in transitions")
    actor_hidden: tuple = _f((256, 256), "actor hidden layer widths, comma separated")
    critic_hidden: tuple = _f((256, 256), "critic hidden layer widths, comma separated")
    critic_layer_norm: bool = _f(True, "LayerNorm in the critic's hidden layers")
    twin_critics: bool = _f(True, "two critics, targets from their minimum (1 critic: DDPG's)")
    num_envs: int = _f(16, "parallel MJX envs stepped together")
    update_ratio: float = _f(
        1.0, "gradient updates per env step (updates per vector step / num_envs)"
    )
    physics: str = _f("rk4-4iter", "MJX solver settings: v5 | rk4-4iter | euler-4iter (see README)")
    steps_per_chunk: int = _f(250, "vector env steps per jitted chunk (host logs in between)")
    eval_episodes: int = _f(10, "greedy episodes in the final evaluation")
    eval_every: int = _f(0, "also run the greedy evaluation every N chunks (0: only at the end)")
    checkpoint_every: int = _f(20, "save an orbax checkpoint every N chunks (and at the end)")
    video_every: int = _f(
        0, "record a greedy episode of lane 0 to videos/ every N chunks and at the end (0: off)"
    )
    distributed: bool = _f(
        False, "join a multi-host run via jax.distributed (same command on every host; README)"
    )
    # -- sweeps: every lane trains in one vmapped program ----------------------------
    seeds: int = _f(1, "number of seeds per grid point: seed, seed+1, ... (lanes of one vmap)")
    sweep: tuple = _f((), "grid of swept fields, set by giving a sweepable flag a comma list")

    def __post_init__(self):
        # No env given: the algorithm's own (an unknown algo is reported by `validate`).
        if not self.env and self.algo in ENV_OF:
            object.__setattr__(self, "env", ENV_OF[self.algo])

    @property
    def updates_per_step(self) -> int:
        """DDPG: gradient updates per vector env step."""
        return int(round(self.update_ratio * self.num_envs))

    @property
    def steps_per_period(self) -> int:
        """DQN: vector env steps per train period (1 unless envs < train_frequency)."""
        return max(1, self.train_frequency // self.num_envs)

    @property
    def updates_per_period(self) -> int:
        """DQN: gradient updates per train period: one per train_frequency env steps."""
        return max(1, self.num_envs // self.train_frequency)

    @property
    def env_steps_per_chunk(self) -> int:
        if self.algo == "dqn":
            return self.periods_per_chunk * self.steps_per_period * self.num_envs
        return self.steps_per_chunk * self.num_envs

    @property
    def num_chunks(self) -> int:
        return -(-self.total_steps // self.env_steps_per_chunk)


DDPG_PRESETS = {
    # Tuned to learn Hopper well (README explains each choice).
    "default": {},
    # The paper's Table II: lr 1e-3, gamma 0.99, tau 0.001, memory 200k, batch 32; one
    # hidden layer per network, the critic's larger (our reading of its Fig. 10).
    "paper": dict(
        actor_lr=1e-3,
        critic_lr=1e-3,
        gamma=0.99,
        tau=0.001,
        memory_size=200_000,
        batch_size=32,
        actor_hidden=(256,),
        critic_hidden=(512,),
        critic_layer_norm=False,
        twin_critics=False,
        target_noise=0.0,
        policy_delay=1,
    ),
}
_DQN_SHARED = dict(
    env="breakout",
    total_steps=1_000_000,
    batch_size=32,
    num_envs=4,
    gamma=0.99,
    eval_every=0,
    checkpoint_every=200,
    fire_on_life_loss=True,
)
DQN_PRESETS = {
    # Tuned for a CPU budget of ~1M agent steps (README): Adam 1e-4, double DQN, a short
    # 250k-step epsilon decay to 0.01, learning from 20k steps, targets every 1k steps.
    "default": dict(_DQN_SHARED, memory_size=500_000, learning_starts=20_000),
    # The paper's Table I: lr 2.5e-4, gamma 0.99, 800k explore steps, epsilon 1 -> 0.1,
    # memory 200k, batch 32. What it leaves open follows Mnih et al. 2015: plain (not
    # double) DQN, 50k steps before learning, a target copy every 10k updates.
    "paper": dict(
        _DQN_SHARED,
        lr=2.5e-4,
        explore_steps=800_000,
        epsilon_start=1.0,
        epsilon_end=0.1,
        memory_size=200_000,
        learning_starts=50_000,
        target_update_every=10_000,
        double_dqn=False,
    ),
}
PRESETS = {"ddpg": DDPG_PRESETS, "dqn": DQN_PRESETS}


def from_preset(preset: str, **overrides) -> RunConfig:
    """A config from a preset of the (overridden) algo, user overrides on top (they win)."""
    algo = overrides.get("algo", RunConfig.algo)
    if algo not in PRESETS:
        raise ConfigError(f"algo={algo!r} is invalid: must be one of {ALGOS}")
    if preset not in PRESETS[algo]:
        raise ConfigError(f"preset={preset!r} is not one of {sorted(PRESETS[algo])}")
    values = {"env": ENV_OF[algo], **PRESETS[algo][preset], **overrides, "preset": preset}
    return RunConfig(**values)


def validate(config: RunConfig) -> RunConfig:
    """Raise ConfigError naming the first bad field; return the config unchanged if fine."""
    from jaxrl_hb.envs.hopper import PHYSICS

    def bad(name, allowed):
        value = getattr(config, name)
        raise ConfigError(f"{name.replace('_', '-')}={value!r} is invalid: must be {allowed}")

    if config.algo not in ALGOS:
        bad("algo", f"one of {ALGOS}")
    if config.env != ENV_OF[config.algo]:
        bad("env", f"{ENV_OF[config.algo]!r} for --algo {config.algo} (pairs: {ENV_OF})")
    if config.preset not in PRESETS[config.algo]:
        bad("preset", f"one of {sorted(PRESETS[config.algo])}")
    if config.lane_batching not in LANE_BATCHING:
        bad("lane_batching", f"one of {list(LANE_BATCHING)}")
    if config.physics not in PHYSICS:
        bad("physics", f"one of {sorted(PHYSICS)}")
    for name in (
        "total_steps",
        "batch_size",
        "memory_size",
        "num_envs",
        "steps_per_chunk",
        "eval_episodes",
        "checkpoint_every",
        "seeds",
    ):
        if getattr(config, name) < 1:
            bad(name, "a positive integer")
    for name in ("eval_every", "video_every"):
        if getattr(config, name) < 0:
            bad(name, "0 (off) or a positive number of chunks")
    if config.seed < 0:
        bad("seed", "a non-negative integer")
    if not 0.0 < config.gamma <= 1.0:
        bad("gamma", "in (0, 1]")
    if not 0.0 < config.tau <= 1.0:
        bad("tau", "in (0, 1]")
    for name in ("actor_lr", "critic_lr"):
        if not getattr(config, name) > 0:
            bad(name, "> 0")
    for name in ("exploration_noise", "target_noise", "target_noise_clip"):
        if not getattr(config, name) >= 0:
            bad(name, ">= 0")
    if config.policy_delay < 1:
        bad("policy_delay", "a positive integer")
    for name in ("actor_hidden", "critic_hidden"):
        widths = getattr(config, name)
        if len(widths) == 0 or any(w < 1 for w in widths):
            bad(name, "one or more positive widths, e.g. 256,256")
    if config.batch_size > config.memory_size:
        bad("batch_size", f"<= memory-size ({config.memory_size})")
    if config.num_envs > config.memory_size:
        bad("num_envs", f"<= memory-size ({config.memory_size})")
    if config.learning_starts < config.batch_size:
        bad("learning_starts", f">= batch-size ({config.batch_size}) so the first batch is full")
    if config.update_ratio <= 0 or config.updates_per_step < 1:
        bad("update_ratio", f"> 0 with update-ratio * num-envs >= 1 (num-envs={config.num_envs})")
    if config.algo == "dqn":
        if config.distributed:
            bad("distributed", "off for --algo dqn (its host callback runs on one device)")
        _validate_dqn(config, bad)
    return config


def _validate_dqn(config: RunConfig, bad) -> None:
    from jaxrl_hb.frame_replay import WINDOW

    for name in ("epsilon_start", "epsilon_end", "eval_epsilon"):
        if not 0.0 <= getattr(config, name) <= 1.0:
            bad(name, "in [0, 1]")
    if not config.lr > 0:
        bad("lr", "> 0")
    if config.explore_steps < 0:
        bad("explore_steps", ">= 0")
    for name in ("target_update_every", "train_frequency", "eval_max_steps", "periods_per_chunk"):
        if getattr(config, name) < 1:
            bad(name, "a positive integer")
    if config.chunk_unroll < 0:
        bad("chunk_unroll", "0 (auto) or a positive number of periods")
    big, small = (
        max(config.num_envs, config.train_frequency),
        min(config.num_envs, config.train_frequency),
    )
    if big % small:
        bad("train_frequency", f"a divisor or multiple of num-envs ({config.num_envs})")
    if config.memory_size // config.num_envs <= 2 * WINDOW:
        bad("memory_size", f"> {2 * WINDOW} steps of num-envs ({config.num_envs}) envs")
    # A chunk samples from the replay as it was at the chunk's start (train_host.py), so
    # learning may start only once a chunk's worth plus one stack window is in.
    first_batch = config.env_steps_per_chunk + 2 * WINDOW * config.num_envs
    if config.learning_starts < first_batch:
        bad(
            "learning_starts",
            f">= {first_batch} (one chunk of {config.env_steps_per_chunk} env steps plus "
            f"{2 * WINDOW} steps of num-envs {config.num_envs})",
        )


def lanes(config: RunConfig) -> list[RunConfig]:
    """One scalar config per lane: the grid of `sweep` values times `seeds` seeds.

    Lane order: grid points in the order given (last field fastest), seeds innermost.
    """
    import itertools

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


def to_hparams(config: RunConfig) -> DDPGHParams | DQNHParams:
    """The sweepable part of a config as float32/int32 array leaves."""
    if config.algo == "dqn":
        return DQNHParams(
            gamma=jnp.float32(config.gamma),
            lr=jnp.float32(config.lr),
            epsilon_start=jnp.float32(config.epsilon_start),
            epsilon_end=jnp.float32(config.epsilon_end),
            explore_steps=jnp.int32(config.explore_steps),
            learning_starts=jnp.int32(config.learning_starts),
            memory_size=jnp.int32(config.memory_size),
            target_update_every=jnp.int32(config.target_update_every),
        )
    return DDPGHParams(
        gamma=jnp.float32(config.gamma),
        tau=jnp.float32(config.tau),
        actor_lr=jnp.float32(config.actor_lr),
        critic_lr=jnp.float32(config.critic_lr),
        exploration_noise=jnp.float32(config.exploration_noise),
        learning_starts=jnp.int32(config.learning_starts),
        memory_size=jnp.int32(config.memory_size),
        target_noise=jnp.float32(config.target_noise),
        target_noise_clip=jnp.float32(config.target_noise_clip),
    )


def to_json_dict(config: RunConfig) -> dict:
    return dataclasses.asdict(config)


def from_json_dict(data: dict) -> RunConfig:
    known = {f.name: f for f in dataclasses.fields(RunConfig)}
    unknown = sorted(set(data) - set(known))
    if unknown:
        raise ConfigError(f"config.json has unknown fields {unknown}")
    values = {k: _tuples(v) for k, v in data.items()}
    return RunConfig(**values)


def _tuples(value):
    """JSON lists back to the (nested) tuples the frozen config holds."""
    return tuple(_tuples(v) for v in value) if isinstance(value, list) else value
