"""The CLI end to end (subprocess, tiny budget; on the probe env, and once on real MJX
Hopper), `jaxrl_hb.evaluate`, and their one-line errors on bad input."""

import json
import os
import shutil

import pytest

from jaxrl_hb.envs.hopper import HopperMJX
from jaxrl_hb.launch import evaluate
from jaxrl_hb.launch.cli import build_parser
from jaxrl_hb.launch.train import main
from jaxrl_hb.store.video import read_mp4

from helpers import TINY, TINY_HOPPER, run_cli, tensorboard_scalars

# Runs the CLI end to end (subprocesses or whole runs): `-m "not slow"` skips it.
pytestmark = pytest.mark.slow


def test_cli_trains_and_fills_the_run_directory(ddpg_run, capsys):
    out, args, proc = ddpg_run
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "compiling" in proc.stderr
    assert "steps/s" in proc.stderr and "ETA" in proc.stderr

    config = json.loads((out / "config.json").read_text())
    assert config["seed"] == 3 and config["gamma"] == 0.95 and config["num_envs"] == 2
    assert config["env"] == "probe"

    records = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()]
    assert [r["env_step"] for r in records] == [20, 40, 60, 80, 100]
    for key in ("episode_return", "episode_length", "critic_loss", "actor_loss", "q_mean"):
        assert key in records[-1]
    assert records[0]["critic_loss"] is None  # no updates before learning starts (40 steps)
    assert records[-1]["critic_loss"] is not None and records[-1]["updates"] == 10 * 2

    assert sorted(os.listdir(out / "checkpoints")) == ["100", "40", "80"]
    scalars = tensorboard_scalars(out / "tensorboard")  # the same scalars as metrics.jsonl
    assert [step for step, _ in scalars["critic_loss"]] == [40, 60, 80, 100]
    assert scalars["critic_loss"][-1][1] == pytest.approx(records[-1]["critic_loss"], rel=1e-6)
    assert sorted(os.listdir(out / "plots")) == ["losses.png", "returns.png"]
    for png in ("losses.png", "returns.png"):
        assert (out / "plots" / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    result = json.loads((out / "eval.json").read_text())
    assert result["episodes"] == 2 and len(result["returns"]) == 2
    assert result["return_mean"] == pytest.approx(sum(result["returns"]) / 2, rel=1e-5)
    assert result["lengths"] == [20, 20]  # the probe truncates every episode at 20 steps

    # A greedy episode filmed at chunk 3 (env step 60) and at the end: one probe frame
    # per step, a 16-pixel band for its one action dimension.
    assert sorted(os.listdir(out / "videos")) == ["step_100.mp4", "step_60.mp4"]
    frames = read_mp4(str(out / "videos" / "step_100.mp4"))
    assert frames.shape == (20, 16, 96, 3)

    # the finished run is never overwritten without --force
    before = (out / "metrics.jsonl").read_text()
    assert main(args) == 2
    assert "already holds a run" in capsys.readouterr().err
    assert (out / "eval.json").exists() and (out / "metrics.jsonl").read_text() == before


def test_an_averaged_actor_run_also_evaluates_its_trained_actor_on_the_same_games(tmp_path):
    """With --actor-average-tau the periodic evaluation plays the same games twice: as
    the average (eval_return) and as the trained actor (eval_return_actor). Training is
    unchanged by the average, so the latter equals a plain run's eval_return."""
    tiny = [*TINY, "--eval-every", "40", "--checkpoint-every", "100", "--video-every", "0"]
    assert main([*tiny, "--out", str(tmp_path / "plain")]) == 0
    assert main([*tiny, "--actor-average-tau", "0.25", "--out", str(tmp_path / "avg")]) == 0

    def evals(run):
        lines = (tmp_path / run / "metrics.jsonl").read_text().splitlines()
        return [json.loads(line) for line in lines if "eval_return" in json.loads(line)]

    plain, averaged = evals("plain"), evals("avg")
    assert [r["env_step"] for r in averaged] == [40, 80]  # every 2 chunks (the end: eval.json)
    assert [r["env_step"] for r in plain] == [40, 80]
    assert all("eval_return_actor" not in r for r in plain)
    assert [r["eval_return_actor"] for r in averaged] == [r["eval_return"] for r in plain]
    assert [r["eval_return"] for r in averaged] != [r["eval_return"] for r in plain]
    plots = tmp_path / "avg" / "plots" / "returns.png"
    assert plots.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # evaluate --trained-actor: the final checkpoint's games through the trained actor,
    # which are the plain run's final evaluation
    assert evaluate.main([str(tmp_path / "avg"), "--trained-actor", "--no-video"]) == 0
    played = tmp_path / "avg" / "evaluations" / "step_100_trained_actor" / "eval.json"
    result, reference = (json.loads(p.read_text()) for p in (played, tmp_path / "plain/eval.json"))
    games = lambda r: [lane["returns"] for lane in r["lanes"]]  # noqa: E731
    assert result["actor"] == "trained" and games(result) == games(reference)
    assert games(json.loads((tmp_path / "avg" / "eval.json").read_text())) != games(reference)


def test_a_tiny_hopper_run_trains_evaluates_and_films(tmp_path, capsys):
    """The real env end to end: MJX Hopper trains, evaluates and films through MuJoCo.
    In-process and learning from the first chunk, so the one training program compiles
    once (the CLI's own process, its warm-up chunk and `evaluate`'s replay of the final
    eval are covered on the probe env)."""
    out = tmp_path / "run"
    # Two chunks of 20 vector steps of 2 envs, learning from env step 40 (the first
    # chunk's end): no warm-up program; one video, at the end.
    hopper = [*TINY_HOPPER, "--periods-per-chunk", "20", "--total-steps", "80"]
    assert main([*hopper, "--video-every", "80", "--out", str(out)]) == 0
    assert "2 hopper envs per lane" in capsys.readouterr().err
    records = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()]
    assert [r["env_step"] for r in records] == [40, 80]
    # Updates from the period that reaches env step 40: the first chunk's last period's 2,
    # then every period's 2.
    assert [r["updates"] for r in records] == [2, 20 * 2]
    assert all(r["critic_loss"] is not None for r in records)
    final = json.loads((out / "eval.json").read_text())
    assert final["episodes"] == 2 and all(1 <= n <= 1000 for n in final["lengths"])
    assert sorted(os.listdir(out / "videos")) == ["step_80.mp4"]
    frames = read_mp4(str(out / "videos" / "step_80.mp4"))
    assert frames.shape[1:] == (240, 320, 3)
    # The final video films the final evaluation's first episode (the same program and
    # key): one frame per video_frame_stride-th step of it.
    stride = HopperMJX.spec.video_frame_stride
    assert len(frames) == -(-final["lengths"][0] // stride)
    # The run's lane played in gymnasium's native Hopper-v5, into a folder of its lane.
    assert evaluate.main([str(out), "--native", "--episodes", "1", "--no-video"]) == 0
    played = json.loads((out / "evaluations" / "native_step_80_lane0" / "eval.json").read_text())
    assert (played["env"], played["lane"], played["env_steps"]) == ("hopper", 0, 80)
    assert len(played["returns"]) == 1 and 1 <= played["lengths"][0] <= 1000


def test_evaluations_and_videos_share_one_compiled_program(tmp_path, monkeypatch):
    """A run that evaluates and films mid-run and at the end, then `jaxrl_hb.evaluate`
    of it (evaluation and a video): each process traces DDPG's evaluation once, so the
    videos compile nothing of their own (a silent recompile fails here)."""
    from jaxrl_hb.algos.ddpg import recipe

    traces = []
    real_make = recipe.make_evaluate

    def counting_make(*args, **kwargs):
        one_lane = real_make(*args, **kwargs)

        def counted(agent_state, key):
            traces.append(1)  # runs only while jit traces
            return one_lane(agent_state, key)

        return counted

    monkeypatch.setattr(recipe, "make_evaluate", counting_make)
    out = tmp_path / "run"
    args = [*TINY, "--eval-every", "40", "--video-every", "40", "--out", str(out)]
    assert main(args) == 0
    assert sorted(os.listdir(out / "videos")) == ["step_100.mp4", "step_40.mp4", "step_80.mp4"]
    assert len(traces) == 1
    traces.clear()
    assert evaluate.main([str(out)]) == 0
    assert (out / "evaluations" / "step_100" / "lane0.mp4").exists()
    assert len(traces) == 1


BAD_INPUTS = [
    (["--algo", "ppo"], "algo='ppo'"),
    (["--env", "walker"], "env='walker'"),
    (["--preset", "fancy"], "preset='fancy'"),
    (["--physics", "rk2"], "physics='rk2'"),
    (["--algo", "dqn", "--lane-batching", "pmap"], "lane-batching='pmap' is invalid"),
    (["--algo", "dqn", "--compute-dtype", "float16"], "compute-dtype='float16' is invalid"),
    (["--compute-dtype", "bfloat16"], "compute-dtype"),  # DQN only
    (["--algo", "dqn", "--reset-every", "-1"], "reset-every=-1 is invalid: must be 0 (never)"),
    (["--reset-every", "1000"], "reset-every"),  # DQN only
    (["--algo", "dqn", "--train-updates", "0"], "train-updates=0 is invalid"),
    (["--train-updates", "2"], "train-updates"),  # DQN only
    (["--algo", "dqn", "--weight-decay", "-0.1"], "weight-decay=-0.1 is invalid"),
    (["--algo", "dqn", "--reset-every", "9", "--encoder-keep", "1.5"], "encoder-keep=1.5 is"),
    (
        ["--algo", "dqn", "--reset-every", "0", "--encoder-keep", "0.5"],
        "encoder-keep=0.5 is invalid: must be 1 unless reset-every is set",
    ),
    (["--algo", "dqn", "--anneal-updates", "-1"], "anneal-updates=-1 is invalid"),
    (
        ["--algo", "dqn", "--n-step", "10", "--n-step-final", "12", "--anneal-updates", "9"],
        "n-step-final=12 is invalid: must be at most n-step (10)",
    ),
    (
        ["--algo", "dqn", "--gamma-start", "0.97"],
        "gamma-start=0.97 is invalid: must be 0 unless anneal-updates is set",
    ),
    (
        ["--algo", "dqn", "--anneal-updates", "100"],
        "anneal-updates=100 is invalid: must be 0 unless n-step-final or gamma-start",
    ),
    (["--algo", "dqn", "--gamma-start", "1", "--anneal-updates", "9"], "gamma-start=1.0 is"),
    (["--anneal-updates", "100"], "anneal-updates"),  # DQN only
    (["--algo", "dqn", "--policy-average-tau", "1.5"], "policy-average-tau=1.5 is invalid"),
    (["--policy-average-tau", "0.01"], "policy-average-tau"),  # DQN only
    (["--total-steps", "0"], "total-steps=0"),
    (["--batch-size", "0"], "batch-size=0"),
    (["--memory-size", "-5"], "memory-size=-5"),
    (
        ["--batch-size", "512", "--memory-size", "256"],
        "batch-size=512 is invalid: must be <= memory-size",
    ),
    (["--num-envs", "0"], "num-envs=0"),
    (["--gamma", "1.5"], "gamma=1.5"),
    (["--tau", "0"], "tau=0.0"),
    (["--actor-lr", "-1"], "actor-lr=-1.0"),
    (["--exploration-noise", "-0.1"], "exploration-noise=-0.1"),
    (["--learning-starts", "10"], "learning-starts=10 is invalid: must be >= batch-size"),
    (["--actor-hidden", "0,256"], "actor-hidden=(0, 256)"),
    (["--update-ratio", "0"], "update-ratio=0.0"),
    (
        ["--preset", "td3", "--weight-norm"],
        "weight-norm=True is invalid: must be off without --batch-renorm",
    ),
    (["--actor-average-tau", "1.5"], "actor-average-tau=1.5 is invalid: must be in [0, 1]"),
    (
        ["--preset", "hyper128", "--critic-hidden", "128,64"],
        "critic-hidden=(128, 64) is invalid: must be one width, repeated per block",
    ),
    (["--hyperspherical"], "batch-renorm=True is invalid: must be off with --hyperspherical"),
    (
        ["--preset", "td3", "--actor-average-tau", "0.01"],
        "actor-average-tau=0.01 is invalid: must be 0 without --batch-renorm",
    ),
    (["--seed", "-1"], "seed=-1"),
    (["--total-steps", "abc"], "invalid int value: 'abc'"),
    (["--critic-hidden", "a,b"], "not comma-separated integers"),
    (["--no-such-flag"], "unrecognized arguments: --no-such-flag"),
    (["--memory-size", "1000000000"], "memory-size=1000000000: the run needs 97.8 GiB"),
    (["--video-every", "-1"], "video-every=-1 is invalid"),
    # inf and nan pass every bound check; integers beyond int32 overflow inside the program
    (["--update-ratio", "inf"], "update-ratio=inf is invalid: must be a finite number"),
    (["--actor-lr", "nan"], "actor-lr=nan is invalid: must be a finite number"),
    (["--gamma", "0.9,inf"], "gamma=inf is invalid: must be a finite number"),
    (["--algo", "dqn", "--lr", "inf"], "lr=inf is invalid: must be a finite number"),
    (["--seed", "9223372036854775808"], "seed=9223372036854775808 is invalid: must be an integer"),
    (["--batch-renorm-warmup", "100000000000"], "batch-renorm-warmup=100000000000 is invalid"),
    (["--algo", "dqn", "--reset-every", "100000000000"], "reset-every=100000000000 is invalid"),
    (["--seed", "2147483647", "--seeds", "2"], "seed=2147483648 is invalid"),  # its 2nd lane
    (["--env", ""], "env='' is invalid: it is empty"),
]


@pytest.mark.parametrize("argv, message", BAD_INPUTS)
def test_bad_input_is_one_line_naming_the_field(argv, message, tmp_path, capsys, refuse_training):
    out = tmp_path / "never-created"
    try:
        code = main([*argv, "--out", str(out)])
    except SystemExit as exit_:  # argparse-level errors
        code = exit_.code
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1, err
    assert err.startswith("error: ") and message in err, err
    assert not out.exists()  # refused before anything was created


def test_resuming_to_fewer_steps_than_the_checkpoint_is_refused(ddpg_run, tmp_path, capsys):
    out, _, _ = ddpg_run
    copy = tmp_path / "run"
    shutil.copytree(out, copy)
    before = {name: (copy / name).read_bytes() for name in ("config.json", "eval.json")}
    assert main(["--resume", str(copy), "--total-steps", "50"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == (
        f"error: total-steps=50 is invalid: must be >= 100, the env step of {copy}'s latest "
        "checkpoint"
    )
    assert {name: (copy / name).read_bytes() for name in before} == before


def test_distributed_without_a_cluster_is_one_line(tmp_path):
    env = {k: v for k, v in os.environ.items() if not k.startswith(("JAX_COORDINATOR", "SLURM"))}
    proc = run_cli("--distributed", "--env", "probe", "--out", str(tmp_path / "d"), env=env)
    err = proc.stderr.strip()
    assert proc.returncode == 2 and len(err.splitlines()) == 1, err
    assert err.startswith("error: distributed: no other processes to join"), err
    assert not (tmp_path / "d").exists()


def test_existing_directory_that_is_not_a_run_is_refused(tmp_path, capsys):
    (tmp_path / "notes.txt").write_text("precious")
    assert main(["--out", str(tmp_path)]) == 2
    assert "is not a run directory" in capsys.readouterr().err
    assert (tmp_path / "notes.txt").read_text() == "precious"


def test_every_config_field_is_documented_in_help():
    text = build_parser().format_help()
    for flag in (
        "--total-steps",
        "--seed",
        "--gamma",
        "--preset",
        "--out",
        "--memory-size",
        "--physics",
        "--update-ratio",
        "--eval-every",
    ):
        assert flag in text
    assert "(default: None)" not in text


def test_paper_preset_is_table_ii():
    from jaxrl_hb.launch.cli import parse_config

    cfg = parse_config(["--preset", "paper"])
    assert (cfg.actor_lr, cfg.critic_lr, cfg.gamma, cfg.tau) == (1e-3, 1e-3, 0.99, 1e-3)
    assert (cfg.memory_size, cfg.batch_size) == (200_000, 32)
    assert (cfg.twin_critics, cfg.target_noise, cfg.policy_delay) == (False, 0.0, 1)  # DDPG
    assert parse_config(["--preset", "paper", "--gamma", "0.8"]).gamma == 0.8  # flags win


def test_non_finite_loss_stops_the_run_and_keeps_good_checkpoints(tmp_path, capsys):
    out = tmp_path / "run"
    # Learning rates this large overflow the critic within a few updates.
    code = main([*TINY, "--actor-lr", "1e30", "--critic-lr", "1e30", "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert code == 3
    assert err.startswith("error: non-finite ") and "at env step" in err, err
    records = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()]
    assert all(r["updates"] == 0 for r in records)  # the bad chunk is not logged
    assert not (out / "eval.json").exists()


def test_evaluate_repeats_the_final_eval_and_films_an_episode(ddpg_run, tmp_path, capsys):
    run, _, proc = ddpg_run
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = tmp_path / "run"
    shutil.copytree(run, out)  # evaluate writes evaluations/ into the run directory
    before = sorted(os.listdir(out))
    assert evaluate.main([str(out)]) == 0
    result = json.loads((out / "evaluations" / "step_100" / "eval.json").read_text())
    final = json.loads((out / "eval.json").read_text())  # written by the training run
    assert result["checkpoint_step"] == 100
    assert result["lanes"][0]["returns"] == final["returns"]  # same keys, same episodes
    assert result["lanes"][0]["lengths"] == final["lengths"]
    video = result["video"]
    assert video["path"] == "lane0.mp4"  # relative to eval.json's folder
    frames = read_mp4(str(out / "evaluations" / "step_100" / video["path"]))
    assert len(frames) == video["frames"] == video["length"] == 20  # one frame per step
    assert sorted(os.listdir(out)) == sorted(set(before) | {"evaluations"})  # nothing else
    assert "greedy return" in capsys.readouterr().out


def _corrupt_copy(out, tmp_path):
    copy = tmp_path / "corrupt"
    shutil.copytree(out, copy)
    for root, _, files in os.walk(copy / "checkpoints" / "100"):
        for name in files:
            if name not in ("_CHECKPOINT_METADATA", "commit_success.txt"):
                (copy / root / name).write_bytes(b"garbage")
    return copy


@pytest.mark.parametrize(
    "case, message",
    [
        ("missing", "is not a directory"),
        ("no-checkpoint", "has no finished checkpoint"),
        ("step", "step=7 has no checkpoint"),
        ("lane", "video-lane=3 is not a lane"),
        ("episodes", "episodes=0 must be >= 1"),
        ("corrupt", "checkpoint 100 cannot be read"),
        ("lane-without-native", "--lane is for --native play"),
        ("seed", "seed=-1 is invalid: must be in [0, 2147483647]"),
        ("trained-actor", "--trained-actor: run_dir="),
    ],
)
def test_evaluate_bad_input_is_one_line(case, message, ddpg_run, tmp_path, capsys):
    out, _, _ = ddpg_run
    argv = {
        "missing": [str(tmp_path / "nope")],
        "step": [str(out), "--step", "7"],
        "lane": [str(out), "--video-lane", "3"],
        "episodes": [str(out), "--episodes", "0"],
        "lane-without-native": [str(out), "--lane", "0"],
        "seed": [str(out), "--native", "--seed", "-1"],
        "trained-actor": [str(out), "--trained-actor"],  # a run without an averaged actor
    }.get(case)
    if case == "no-checkpoint":
        (tmp_path / "fresh").mkdir()
        (tmp_path / "fresh" / "config.json").write_text((out / "config.json").read_text())
        argv = [str(tmp_path / "fresh")]
    if case == "corrupt":
        argv = [str(_corrupt_copy(out, tmp_path)), "--no-video"]
    assert evaluate.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("error: ") and message in err, err
