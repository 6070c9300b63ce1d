"""DQN's own config: the fields only it reads, its presets and its checks.

The fields shared by every algorithm are in `jaxrl_hb/launch/config.py`; the presets here
override those whose defaults do not suit Breakout (batch, envs, memory, steps). A
field declared with sweep=True is a leaf of DQN's hyperparameters (`to_hparams`); its
`check` is run for it alone, and `validate` holds the checks that relate fields.
"""

from dataclasses import dataclass

from jaxrl_hb.core import fields
from jaxrl_hb.core.fields import (
    at_least,
    greater_than,
    in_range,
    one_of,
    positive_integer,
    reject,
    setting,
)
from jaxrl_hb.replay.frames import window

# How DQN lanes share a computation (recipe.lanes_unrolled): auto picks per backend.
LANE_BATCHING = ("auto", "vmap", "unroll")
COMPUTE_DTYPES = ("float32", "bfloat16")


@dataclass(frozen=True)
class DQNSettings:
    lr: float = setting(1e-4, "Adam learning rate", sweep=True, check=greater_than(0))
    epsilon_start: float = setting(
        1.0, "exploration epsilon at step 0", sweep=True, check=in_range(0, 1)
    )
    epsilon_end: float = setting(
        0.01, "epsilon after explore-steps", sweep=True, check=in_range(0, 1)
    )
    explore_steps: int = setting(
        250_000, "env steps over which epsilon falls linearly", sweep=True, check=at_least(0)
    )
    target_update_every: int = setting(
        250,
        "gradient updates between target-network copies",
        sweep=True,
        check=positive_integer(),
    )
    double_dqn: bool = setting(True, "double-DQN targets (online argmax, target value)")
    n_step: int = setting(
        1,
        "n-step returns: sum up to n rewards, cut at a life loss or game end",
        check=positive_integer("a positive integer (1: one-step targets)"),
    )
    anneal_updates: int = setting(
        0,
        "gradient updates after the start and after each reset over which the n-step "
        "horizon falls to n-step-final and the discount rises from gamma-start to gamma, "
        "both geometrically (BBF: 10000; 0: no annealing)",
        check=at_least(0, "0 (no annealing) or a positive number of updates"),
    )
    n_step_final: int = setting(
        0,
        "the n-step horizon at the end of each annealing (BBF: 3; 0: n-step throughout)",
        check=at_least(0, "0 (n-step throughout) or a horizon from 1 to n-step"),
    )
    gamma_start: float = setting(
        0.0,
        "the discount at the start of each annealing (BBF: 0.97; 0: gamma throughout)",
        check=in_range(0, 1, high_open=True),
    )
    policy_average_tau: float = setting(
        0.0,
        "evaluation, videos and exports act with a Polyak average of the Q-network, "
        "moved at this rate per update and restarted at a reset; the periodic evaluation "
        "also plays the network itself (eval_return_actor); training is unchanged (0: "
        "the network itself)",
        check=in_range(0, 1),
    )
    dueling: bool = setting(False, "dueling Q head: value and advantage streams")
    head_width: int = setting(
        0,
        "units of the Q head's hidden layer: each dueling stream's, or the plain head's "
        "(0: 256 per dueling stream, 512 plain)",
        check=at_least(0, "0 (the head's own width) or a positive number of units"),
    )
    augment: bool = setting(
        False, "random shifts (+-4 px, edge padded) of s and s' in every update (DrQ)"
    )
    reset_every: int = setting(
        0,
        "gradient updates between resets: the dense layers drawn afresh and Adam "
        "restarted, the conv encoder kept (0: never)",
        check=at_least(0, "0 (never) or a positive number of updates"),
    )
    encoder_keep: float = setting(
        1.0,
        "at a reset, the share of its weights the conv encoder keeps; the rest is a "
        "fresh draw (shrink and perturb; 1: kept, BBF: 0.5)",
        check=in_range(0, 1),
    )
    weight_decay: float = setting(
        0.0,
        "decoupled weight decay: every update also takes lr * weight-decay * params "
        "off the parameters (AdamW; 0: none, BBF: 0.1)",
        check=at_least(0),
    )
    fire_on_life_loss: bool = setting(
        True, "press FIRE on the step after a life is lost (serves the next ball)"
    )
    compute_dtype: str = setting(
        "float32",
        "dtype of the Q-network's convolutions and dense layers (bfloat16: mixed "
        "precision; parameters, optimizer state and loss stay float32)",
        check=one_of(COMPUTE_DTYPES),
    )
    train_frequency: int = setting(
        4, "env steps (summed over envs) per gradient update", check=positive_integer()
    )
    train_updates: int = setting(
        1,
        "gradient updates each train-frequency env steps, each on its own batch (2: "
        "twice the replay ratio, as in SR-SPR and BBF)",
        check=positive_integer(),
    )
    eval_epsilon: float = setting(
        0.01, "epsilon of evaluation games (stops a no-FIRE stall)", check=in_range(0, 1)
    )
    eval_max_steps: int = setting(
        27_000, "cap on agent steps per evaluation game", check=positive_integer()
    )
    chunk_unroll: int = setting(
        0,
        "periods unrolled in the chunk's scan (auto: chosen per backend)",
        check=at_least(0, "0 (auto) or a positive number of periods"),
    )
    lane_batching: str = setting(
        "auto",
        "sweeps: lanes as one vmap or unrolled per lane (auto: chosen per backend)",
        check=one_of(LANE_BATCHING),
    )

    @property
    def steps_per_period(self) -> int:
        """Vector env steps per train period (1 unless envs < train_frequency)."""
        return max(1, self.train_frequency // self.num_envs)

    @property
    def updates_per_period(self) -> int:
        """Gradient updates per train period: train_updates per train_frequency env steps."""
        return max(1, self.num_envs // self.train_frequency) * self.train_updates


_SHARED = dict(
    env="breakout",
    total_steps=1_000_000,
    batch_size=32,
    num_envs=4,
    gamma=0.99,
    eval_every=0,
    checkpoint_every=6_400,  # env steps: 200 chunks of 32
    periods_per_chunk=8,
)
# DrQ(epsilon)-style for the Atari-100k budget (Kostrikov et al. 2020; Agarwal et al.
# 2021): 10-step returns, double + dueling, random shifts, one update per agent step
# with the target refreshed on every update, epsilon 1 -> 0.01 over 5k steps, learning
# from 1,600 steps, near-greedy (0.001) evaluation. Chunks of 2 periods (8 updates):
# unrolled on CPU, 8 periods of 4 updates would take minutes to compile.
DATA_EFFICIENT = dict(
    _SHARED,
    total_steps=100_000,
    memory_size=100_000,
    learning_starts=1_600,
    explore_steps=5_000,
    epsilon_end=0.01,
    lr=1e-4,
    n_step=10,
    dueling=True,
    augment=True,
    double_dqn=True,
    train_frequency=1,
    target_update_every=1,
    eval_epsilon=0.001,
    periods_per_chunk=2,
    checkpoint_every=5_000,  # env steps: 625 chunks of 8
)
# DATA_EFFICIENT at twice its replay ratio (two updates per agent step, each on a batch
# of 16: the same samples per step), the dense layers redrawn every 40k updates (SR-SPR,
# BBF), and greedy play through a Polyak average of the Q-network. On Breakout's 4
# seeds at 100k agent steps it scores 20.7 against DATA_EFFICIENT's 16.0, at a similar
# CPU cost per agent step; read through the network itself the same agents score 14.4,
# so most of the gain is the average's (BENCHMARKS.md, "DQN on Breakout").
REPLAY_RATIO_2 = dict(
    DATA_EFFICIENT,
    batch_size=16,
    train_updates=2,
    reset_every=40_000,
    policy_average_tau=0.0005,
)
PRESETS = {
    # What learns Breakout the most per CPU-second of the presets measured.
    "default": REPLAY_RATIO_2,
    # DrQ(epsilon)-style at one update per agent step: what the experiments' `long`
    # budget and most recorded Breakout runs ran.
    "data-efficient": DATA_EFFICIENT,
    # Nature-DQN-style for ~1M agent steps (the former default; the experiments' `cpu`
    # budget runs it): Adam 1e-4, double DQN, a 250k-step epsilon decay to 0.01,
    # learning from 20k steps, targets every 250 updates (1k agent steps).
    "nature": dict(_SHARED, memory_size=500_000, learning_starts=20_000),
    # The paper's Table I: lr 2.5e-4, gamma 0.99, 800k explore steps, epsilon 1 -> 0.1,
    # memory 200k, batch 32. What it leaves open follows Mnih et al. 2015: plain (not
    # double) DQN, 50k steps before learning, a target copy every 10k updates.
    "paper": dict(
        _SHARED,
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

# Measured (BENCHMARKS.md, "DQN on Breakout": two runs of 2 seeds each per preset):
# printed at the end of a run of exactly this preset and budget
# (launch/results.expected_return_line).
EXPECTED_RETURNS = {
    ("default", 100_000): "about 21 (4 seeds of these settings measured: 20.8, 26.8, 19.4 "
    "and 15.9 over 10 full games each; the published DrQ(epsilon) scores 16.1-19.8)",
    ("data-efficient", 100_000): "about 16 (4 seeds of these settings measured: 12.5, "
    "16.7, 17.8 and 17.1 over 10 full games each)",
}

# The name the registry reads (algos.base.algorithm_from).
Settings = DQNSettings
# A run config's sweepable fields as array leaves (the recipe's hparams).
to_hparams = fields.to_hparams


def env_steps_per_chunk(config) -> int:
    return config.periods_per_chunk * config.steps_per_period * config.num_envs


def validate(config) -> None:
    """Raise ConfigError naming the first bad relation between DQN fields, or a shared
    field DQN cannot take (each field's own check has run: `fields.check_fields`)."""
    if config.n_step_final > config.n_step:
        reject(config, "n_step_final", f"at most n-step ({config.n_step}): the horizon falls")
    if (config.n_step_final or config.gamma_start) and not config.anneal_updates:
        field = "n_step_final" if config.n_step_final else "gamma_start"
        reject(config, field, "0 unless anneal-updates is set (it is where annealing ends)")
    if config.anneal_updates and not (config.n_step_final or config.gamma_start):
        reject(config, "anneal_updates", "0 unless n-step-final or gamma-start says what to anneal")
    if config.encoder_keep != 1.0 and not config.reset_every:
        reject(config, "encoder_keep", "1 unless reset-every is set (the share is kept at a reset)")
    big = max(config.num_envs, config.train_frequency)
    small = min(config.num_envs, config.train_frequency)
    if big % small:
        reject(config, "train_frequency", f"a divisor or multiple of num-envs ({config.num_envs})")
    slots = 2 * window(config.n_step)
    if config.memory_size // config.num_envs <= slots:
        reject(config, "memory_size", f"> {slots} steps of num-envs ({config.num_envs}) envs")
    # A chunk samples from the replay as it was at the chunk's start (loop.py: write_deferred), so
    # learning may start only once a chunk's worth plus one transition's window is in.
    first_batch = env_steps_per_chunk(config) + slots * config.num_envs
    if config.learning_starts < first_batch:
        reject(
            config,
            "learning_starts",
            f">= {first_batch} (one chunk of {env_steps_per_chunk(config)} env steps plus "
            f"{slots} steps of num-envs {config.num_envs})",
        )
