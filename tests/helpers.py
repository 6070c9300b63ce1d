"""Small builders shared by tests: tiny CLI runs, a DDPG loop on the probe env that
compiles in seconds, a trace counter and a TensorBoard reader."""

import os

import jax
import jax.numpy as jnp

from jaxrl_hb.algos.ddpg.agent import make_ddpg
from jaxrl_hb.engine.loop import Loop, make_jax_env_loop
from jaxrl_hb.envs.probe import ConstantRewardProbe
from jaxrl_hb.launch.config import hparams_class
from jaxrl_hb.replay.uniform import example_transition, make_uniform_buffer

INT_FIELDS = ("learning_starts", "memory_size")

# DDPG CLI flags of a run that compiles and trains in seconds: 5 chunks of 20 steps.
TINY_FLAGS = [
    "--num-envs",
    "2",
    "--periods-per-chunk",
    "10",
    "--total-steps",
    "100",
    "--learning-starts",
    "40",
    "--batch-size",
    "32",
    "--memory-size",
    "1000",
    "--eval-episodes",
    "2",
    "--checkpoint-every",
    "40",  # env steps: every 2 chunks of 20
    "--actor-hidden",
    "32",
    "--critic-hidden",
    "32",
    # Greedy play through the trained actor: one evaluation per due chunk, not two (the
    # default preset's averaged actor has its own tests in test_cli and test_ddpg).
    "--actor-average-tau",
    "0",
    # One update per env step, half the default's: these runs test the loop, not the
    # replay ratio (test_baseline_reuse checks the default's, test_ddpg its learning).
    "--update-ratio",
    "1",
]
# On the probe env (what the CLI, resume, fault and sweep tests train) and on real MJX
# Hopper with its fastest physics (the few end-to-end runs of the real env).
TINY = ["--env", "probe", *TINY_FLAGS]
TINY_HOPPER = ["--env", "hopper", "--physics", "euler-4iter", *TINY_FLAGS]
# The shared finished DDPG run (`ddpg_run` in conftest.py) is TINY_RUN with
# `--video-every 60` (every 3 chunks); the fault and resume tests compare their runs to it.
TINY_RUN = [*TINY, "--seed", "3", "--gamma", "0.95"]

# DQN CLI flags of a run of 12 chunks of 8 env steps, learning from step 32.
DQN_FLAGS = [
    "--algo",
    "dqn",
    "--preset",
    "nature",  # 1-step targets, plain head: the settings these tiny runs were sized for
    "--num-envs",
    "2",
    "--train-frequency",
    "2",
    "--periods-per-chunk",
    "4",
    "--chunk-unroll",
    "1",
    "--total-steps",
    "96",
    "--learning-starts",
    "32",
    "--memory-size",
    "400",
    "--batch-size",
    "8",
    "--eval-episodes",
    "2",
    "--eval-max-steps",
    "150",
    "--checkpoint-every",
    "32",  # env steps: every 4 chunks of 8
]
DQN_TINY = [*DQN_FLAGS, "--env", "pixel-probe"]
DQN_TINY_BREAKOUT = [*DQN_FLAGS, "--env", "breakout"]

# The sweep several tests share (8 lanes): 2 gammas x 2 memory sizes x 2 seeds.
SWEEP = ["--gamma", "0.99,0.9", "--memory-size", "500,1000", "--seeds", "2"]


def probe_hparams(**overrides):
    values = dict(
        gamma=0.9,
        tau=0.05,
        actor_lr=1e-3,
        critic_lr=1e-3,
        exploration_noise=0.2,
        learning_starts=64,
        memory_size=2048,
        target_noise=0.0,
        target_noise_clip=0.5,
    )
    values.update(overrides)
    return hparams_class("ddpg")(
        **{
            k: jnp.asarray(v, jnp.int32 if k in INT_FIELDS else jnp.float32)
            for k, v in values.items()
        }
    )


def probe_trainer(
    penalty=0.0,
    num_envs=4,
    periods_per_chunk=25,
    updates_per_step=4,
    memory=2048,
    batch=32,
    num_critics=1,
    policy_delay=1,
    num_lanes=None,
    **agent_options,
):
    """agent_options: more `make_ddpg` settings (e.g. batch_renorm=True).

    num_lanes=None: the loop of one lane without its lane axis (`single_lane`); an int:
    the laned loop itself.
    """
    env = ConstantRewardProbe(num_envs=num_envs, penalty=penalty)
    agent = make_ddpg(
        env.obs_dim,
        env.action_dim,
        (32,),
        (32, 32),
        num_critics=num_critics,
        policy_delay=policy_delay,
        **agent_options,
    )
    buffer = make_uniform_buffer(
        memory, batch, num_envs, example_transition(env.obs_dim, env.action_dim)
    )
    trainer = make_jax_env_loop(
        env,
        agent,
        buffer,
        periods_per_chunk,
        updates_per_step,
        num_lanes or 1,
        memory_size_of=lambda hparams: hparams.memory_size,
    )
    return env, agent, (trainer if num_lanes else single_lane(trainer))


def single_lane(loop: Loop) -> Loop:
    """A one-lane loop seen without its lane axis: init(key, hparams) and
    run_chunk(state, hparams, learn=True) take and give unlaned trees."""
    add = lambda tree: jax.tree.map(lambda x: x[None], tree)  # noqa: E731
    drop = lambda tree: jax.tree.map(lambda x: x[0], tree)  # noqa: E731

    def init(key, hparams):
        return drop(loop.init(add(key), add(hparams)))

    def run_chunk(state, hparams, learn=True):
        return drop(loop.run_chunk(add(state), add(hparams), learn))

    return Loop(init=init, run_chunk=run_chunk)


def tensorboard_scalars(log_dir) -> dict:
    """{tag: [(step, value), ...]} from the TensorBoard event files under log_dir.

    Event files are TFRecords (u64 length, u32 crc, payload, u32 crc) of Event protos.
    """
    import pathlib
    import struct

    from tensorboardX.proto import event_pb2

    scalars: dict = {}
    for path in sorted(pathlib.Path(log_dir).rglob("events.out.tfevents.*")):
        data = path.read_bytes()
        offset = 0
        while offset < len(data):
            (length,) = struct.unpack("<Q", data[offset : offset + 8])
            payload = data[offset + 12 : offset + 12 + length]
            offset += 12 + length + 4
            event = event_pb2.Event.FromString(payload)
            for value in event.summary.value:
                scalars.setdefault(value.tag, []).append((event.step, value.simple_value))
    return scalars


def run_cli(*args, timeout=900, **kwargs):
    """`python -m jaxrl_hb.run ARGS` in a subprocess: the CompletedProcess (text output)."""
    import subprocess
    import sys

    cmd = [sys.executable, "-m", "jaxrl_hb.run", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, **kwargs)


def read_records(run_dir, drop=("wall_time",)) -> list[dict]:
    """metrics.jsonl of a run directory, without the fields in `drop`."""
    import json
    import pathlib

    lines = (pathlib.Path(run_dir) / "metrics.jsonl").read_text().splitlines()
    return [{k: v for k, v in json.loads(line).items() if k not in drop} for line in lines]


def count_chunk_traces(monkeypatch) -> dict:
    """Count the traces of DDPG's chunk program, by `learn`, in every runtime built after
    this call: {False: n, True: m}. A trace is a compile, so a count above one per runtime
    means the program was compiled again for a state or hparams of another shape or type.
    """
    from jaxrl_hb.algos.ddpg import recipe

    counts = {False: 0, True: 0}
    real_make = recipe.make_jax_env_loop

    def counting_make(*args, **kwargs):
        loop = real_make(*args, **kwargs)

        def run_chunk(state, hparams, learn=True):
            counts[learn] += 1  # runs only while jit traces
            return loop.run_chunk(state, hparams, learn)

        return Loop(init=loop.init, run_chunk=run_chunk)

    monkeypatch.setattr(recipe, "make_jax_env_loop", counting_make)
    return counts


def fill_disk(directory) -> None:
    """Write zeros under `directory` until its filesystem is full (ENOSPC)."""
    import errno
    import os
    import shutil

    free = shutil.disk_usage(directory).free
    assert free > 4 << 20, f"the run itself left only {free} bytes free: the test cannot fill"
    block = b"\0" * 65536
    # Unbuffered: a buffered file keeps the bytes of the write that failed and raises
    # ENOSPC a second time when it is closed, outside the except.
    fd = os.open(os.path.join(directory, "ballast"), os.O_WRONLY | os.O_CREAT, 0o644)
    try:
        while True:
            os.write(fd, block)
    except OSError as err:
        assert err.errno == errno.ENOSPC, err
    finally:
        os.close(fd)


def write_record_run(path, argv, lanes):
    """A finished run's record written by hand: config from `argv`, and per lane (its
    seed and swept values, its periodic evals, its final games) the metrics rows and the
    eval.json entry. -> path."""
    import json
    import os

    from jaxrl_hb.launch import cli
    from jaxrl_hb.launch.config import save_run_config
    from jaxrl_hb.store import rundir

    config, _, _ = cli.parse_args(argv + ["--out", str(path)])
    os.makedirs(path)
    save_run_config(str(path), config)
    rows, entries = [], []
    for lane, (tag, evals, games) in enumerate(lanes):
        for i, value in enumerate(evals):
            # As the launcher writes them: metrics, then lane and its values.
            metrics = {"loss": 0.5, "q_mean": 2.0, "eval_return": value}
            rows.append({"env_step": 100 * (i + 1), **metrics, "lane": lane, **tag})
        entries.append({**tag, "return_mean": sum(games) / len(games), "returns": games})
    with open(path / rundir.METRICS_FILE, "w") as f:
        f.writelines(json.dumps(row) + "\n" for row in rows)
    with open(path / rundir.EVAL_FILE, "w") as f:
        json.dump({"env_steps": 100 * len(lanes[0][1]), "episodes": 4, "lanes": entries}, f)
    return path


KEPT_DQN_BASELINE = os.path.join(
    os.path.dirname(__file__), "..", "experiments", "dqn_baseline", "figures", "long_run"
)


def kept_seeds(record: str = KEPT_DQN_BASELINE) -> int:
    """How many seeds per value a committed experiment record holds (dqn_baseline's long
    one by default), for tests that must not break when seeds are added to it."""
    from jaxrl_hb.launch.config import load_run_config

    return load_run_config(record, "the kept record").seeds
