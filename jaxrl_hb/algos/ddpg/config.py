"""DDPG's own config: the fields only it reads, its presets and its checks.

The fields shared by every algorithm (gamma, learning_starts, memory_size, batch_size,
num_envs, ...) are in `jaxrl_hb/launch/config.py`; their defaults are this algorithm's.
A field declared with sweep=True is a leaf of DDPG's hyperparameters (`to_hparams`);
its `check` is run for it alone, and `validate` holds the checks that relate fields.
"""

from dataclasses import dataclass
from importlib import metadata

from jaxrl_hb.core import fields
from jaxrl_hb.core.fields import (
    at_least,
    greater_than,
    in_range,
    one_of,
    positive_integer,
    reject,
    setting,
    widths,
)
from jaxrl_hb.envs.mujoco_v5 import PHYSICS
from jaxrl_hb.envs.registry import ENVS, check_env, default_physics


@dataclass(frozen=True)
class DDPGSettings:
    tau: float = setting(
        0.005, "soft target update rate", sweep=True, check=in_range(0, 1, low_open=True)
    )
    actor_lr: float = setting(3e-4, "actor Adam learning rate", sweep=True, check=greater_than(0))
    critic_lr: float = setting(3e-4, "critic Adam learning rate", sweep=True, check=greater_than(0))
    exploration_noise: float = setting(
        0.1, "std of Gaussian action noise (action units)", sweep=True, check=at_least(0)
    )
    target_noise: float = setting(
        0.2,
        "std of the smoothing noise on target actions (0: DDPG's)",
        sweep=True,
        check=at_least(0),
    )
    target_noise_clip: float = setting(
        0.5, "the target smoothing noise is clipped to +-this", sweep=True, check=at_least(0)
    )
    policy_delay: int = setting(
        2,
        "actor and target updates every N critic updates (1: DDPG's)",
        check=positive_integer(),
    )
    actor_hidden: tuple = setting(
        (256, 256), "actor hidden layer widths, comma separated", check=widths()
    )
    critic_hidden: tuple = setting(
        (256, 256), "critic hidden layer widths, comma separated", check=widths()
    )
    critic_layer_norm: bool = setting(True, "LayerNorm in the critic's hidden layers")
    twin_critics: bool = setting(True, "two critics, targets from their minimum (1: DDPG's)")
    update_ratio: float = setting(
        1.0, "gradient updates per env step (updates per vector step / num_envs)"
    )
    batch_renorm: bool = setting(
        False,
        "CrossQ-style: batch renorm in actor and critic, no target networks, one joint "
        "critic pass on (s,a) and (s',a')",
    )
    batch_renorm_momentum: float = setting(
        0.01,
        "batch renorm: running statistics move by this per step",
        check=in_range(0, 1, low_open=True, high_open=True),
    )
    batch_renorm_warmup: int = setting(
        100_000, "batch renorm: plain batch norm for this many training steps", check=at_least(0)
    )
    weight_norm: bool = setting(
        False,
        "with --batch-renorm: after every step, the hidden layers' weights are scaled back "
        "to unit norm per unit (CrossQ+WN), which batch renorm makes the output invariant to",
    )
    actor_average_tau: float = setting(
        0.0,
        "with --batch-renorm: greedy evaluation, videos and exports act with a Polyak "
        "average of the actor, moved at this rate per actor step, and the periodic "
        "evaluation also plays the actor itself (eval_return_actor); training is unchanged "
        "(0: the actor itself)",
        check=in_range(0, 1),
    )
    hyperspherical: bool = setting(
        False,
        "SimbaV2-style networks on TD3: running-normalised inputs, unit-norm features and "
        "weights, residual blocks; --actor-hidden/--critic-hidden give one width per "
        "block, all equal (e.g. 128 for one block)",
    )
    adam_beta1: float = setting(
        0.9, "Adam's first-moment decay (CrossQ: 0.5)", check=in_range(0, 1, high_open=True)
    )
    # "" until the run config is built: then the env's own default (`__post_init__`).
    physics: str = setting(
        "",
        "MJX solver settings (default: the env's fastest that keeps its v5 dynamics: "
        "hopper, walker2d rk4-4iter; halfcheetah euler-4iter)",
        check=one_of(sorted(PHYSICS)),
    )

    def __post_init__(self):
        # A run config's own __post_init__ (launch.config.RunConfig) fills in the env
        # first; then an unset physics becomes that env's default.
        parent = getattr(super(), "__post_init__", None)
        if parent is not None:
            parent()
        if not self.physics:
            object.__setattr__(self, "physics", default_physics(getattr(self, "env", "")))

    @property
    def updates_per_step(self) -> int:
        """Gradient updates per vector env step."""
        return int(round(self.update_ratio * self.num_envs))


# CrossQ-style (Bhatt et al. 2024) on the TD3 actor: batch renorm instead of target
# networks, Adam 1e-3 with beta1 0.5, actor every 3rd update, learning from 5k steps;
# 12 envs so a vector step's 12 updates tile into blocks of 3.
_CROSSQ = dict(
    batch_renorm=True,
    critic_layer_norm=False,
    actor_lr=1e-3,
    critic_lr=1e-3,
    adam_beta1=0.5,
    policy_delay=3,
    learning_starts=5_000,
    num_envs=12,
)
_CROSSQ_128 = dict(_CROSSQ, actor_hidden=(128, 128), critic_hidden=(128, 128))
PRESETS = {
    # What learns Hopper the most per CPU-second of those measured (BENCHMARKS.md,
    # "Hopper presets"): CrossQ-style with 2x128 actor and critic at two updates per env
    # step, played greedily through a Polyak average of the actor at a fifth of TD3's
    # rate. On 3 seeds to 300k it passed the one-update learner's curve from 60k on, at
    # the cost per env step of the 2x256 learner at one update (BENCHMARKS.md, "two
    # updates per env step"). The average trains the same agents and evens out the dips
    # of the actor: at 0.001 no evaluation after 150k fell below 60% of its seed's best,
    # where TD3's 0.005 let one fall to 1415 (BENCHMARKS.md, "a slower average").
    # Its budget, 105k env steps (35 chunks), keeps the README's first command at about
    # 20 minutes on 2 cores; by then its 3 seeds averaged 3154 (BENCHMARKS.md).
    "default": dict(_CROSSQ_128, actor_average_tau=0.001, update_ratio=2.0, total_steps=105_000),
    # The default until two updates per env step: the same learner at one, half the CPU
    # per env step, through TD3's rate; its recorded run is `default-avg-300k`.
    "crossq128-avg": dict(_CROSSQ_128, actor_average_tau=0.005),
    # The same learner played through the trained actor itself: the default before the
    # averaged actor, and what its recorded runs `crossq128` and `default-300k` ran.
    "crossq128": dict(_CROSSQ_128),
    # TD3 (Fujimoto et al. 2018) with a LayerNorm critic: the settings' own defaults.
    # Its 16 envs make 4,000-step chunks: a checkpoint every 20 of them, as the default's.
    "td3": dict(checkpoint_every=80_000),
    # CrossQ-style at 2x256: faster per env step (3028 at 96k against 1605 at 90k), at
    # 2.8x the cost per update.
    "crossq": dict(_CROSSQ),
    # TD3 on SimbaV2-style hyperspherical networks (Lee et al. 2025): one residual block
    # of width 128 in actor and critic, SimbaV2's Adam rate 1e-4 (without its decay), at
    # two updates per env step on 12 envs, learning from 5k steps as the CrossQ presets.
    # Its run `hyper128-300k` (BENCHMARKS.md, "Hyperspherical networks") scored 1107 at
    # 105k against the default's 3154, at 2.9x the default's cost per env step.
    "hyper128": dict(
        hyperspherical=True,
        critic_layer_norm=False,
        actor_hidden=(128,),
        critic_hidden=(128,),
        actor_lr=1e-4,
        critic_lr=1e-4,
        update_ratio=2.0,
        num_envs=12,
        learning_starts=5_000,
    ),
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
        checkpoint_every=80_000,  # 20 chunks of 4,000 env steps, as td3's
    ),
}

# Measured: the evaluations of 3 seeds of each preset at its budget (BENCHMARKS.md: the
# default's at 105k are `default-utd2-tau001-300k`'s, crossq128-avg's at 150k
# `default-avg-300k`'s), printed at the end of
# a run of exactly this preset and budget (results.expected_return_line). The default's
# is the README's first command.
EXPECTED_RETURNS = {
    ("default", 105_000): "about 3,150 (3 seeds measured there, through the averaged "
    "actor: 3,004, 3,183, 3,274; a single 10-episode evaluation can dip to ~1,500 "
    "before 90k and recover)",
    ("crossq128-avg", 150_000): "about 3,200 (3 seeds measured there, through the "
    "averaged actor: 3,206, 3,294, 3,219; a single 10-episode evaluation can dip to "
    "~1,500 and recover)",
}

# The name the registry reads (algos.base.algorithm_from).
Settings = DDPGSettings
# A run config's sweepable fields as array leaves (the recipe's hparams).
to_hparams = fields.to_hparams


def env_steps_per_chunk(config) -> int:
    return config.periods_per_chunk * config.num_envs  # a period is one vector step


def jax_release() -> tuple[int, int]:
    """(major, minor) of the installed jax, read without importing it."""
    major, minor = metadata.version("jax").split(".")[:2]
    return int(major), int(minor)


def check_hyperspherical(config) -> None:
    """The settings a hyperspherical learner cannot take with it (ConfigError)."""
    if config.batch_renorm:
        reject(config, "batch_renorm", "off with --hyperspherical (a TD3 learner)")
    if config.critic_layer_norm:
        reject(config, "critic_layer_norm", "off with --hyperspherical (it normalises the critic)")
    for name in ("actor_hidden", "critic_hidden"):
        if len(set(getattr(config, name))) != 1:
            reject(config, name, "one width, repeated per block, with --hyperspherical")
    if jax_release() < (0, 11):
        # Measured: under jax 0.10.2 on CPU its compiled training chunk stalls at 0% CPU
        # and never returns (the same update outside the loop runs); 0.12.1 runs it.
        reject(
            config,
            "hyperspherical",
            f"off under jax {metadata.version('jax')}: it needs jax >= 0.11 (the Python "
            "3.12 install), whose CPU runtime runs its training chunk",
        )


def validate(config) -> None:
    """Raise ConfigError naming the first bad relation between DDPG fields (each
    field's own check has run: `fields.check_fields`)."""
    check_env(config.env)  # a brax env: ConfigError if brax or the env is missing
    offered = getattr(ENVS.get(config.env), "physics", ())  # the MJX envs' settings
    if offered and config.physics not in offered:
        reject(config, "physics", f"one of {sorted(offered)} for --env {config.env}")
    if config.weight_norm and not config.batch_renorm:
        reject(config, "weight_norm", "off without --batch-renorm (it relies on batch renorm)")
    if config.actor_average_tau and not config.batch_renorm:
        reject(
            config,
            "actor_average_tau",
            "0 without --batch-renorm (TD3's target actor is already an average)",
        )
    if config.hyperspherical:
        check_hyperspherical(config)
    if config.batch_renorm and config.critic_layer_norm:
        reject(config, "critic_layer_norm", "off with --batch-renorm (it normalises the critic)")
    if config.update_ratio <= 0 or config.updates_per_step < 1:
        reject(
            config,
            "update_ratio",
            f"> 0 with update-ratio * num-envs >= 1 (num-envs={config.num_envs})",
        )
