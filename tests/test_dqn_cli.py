"""DQN through the CLI: run directory, metrics, eval, videos, resume (on the pixel probe),
one run on real ALE Breakout, and bad input."""

import json
import os
import shutil

import pytest

from jaxrl_hb.launch import evaluate
from jaxrl_hb.launch.train import main
from jaxrl_hb.store.video import read_mp4

from helpers import DQN_TINY_BREAKOUT, run_cli

# Runs the CLI end to end (subprocesses or whole runs): `-m "not slow"` skips it.
pytestmark = pytest.mark.slow


def _records(run_dir):
    return [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]


def replay_final_eval(out, result):
    """`jaxrl_hb.evaluate OUT` on a run that ended at env step 96: its games must repeat the
    final eval's returns and lengths. The film it made: (its eval.json entry, its frames)."""
    assert evaluate.main([str(out)]) == 0
    again = json.loads((out / "evaluations" / "step_96" / "eval.json").read_text())
    assert again["lanes"][0]["returns"] == result["returns"]
    assert again["lanes"][0]["lengths"] == result["lengths"]
    return again["video"], read_mp4(str(out / "evaluations" / "step_96" / again["video"]["path"]))


def test_dqn_run_directory(dqn_run):
    out, _, proc = dqn_run
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "replay 2.7 MiB (1 x 400 transitions)" in proc.stderr  # memory printed at start
    assert "2 pixel-probe envs per lane" in proc.stderr and "steps/s" in proc.stderr

    config = json.loads((out / "config.json").read_text())
    assert config["algo"] == "dqn" and config["env"] == "pixel-probe" and config["seed"] == 5
    records = _records(out)
    assert [r["env_step"] for r in records] == list(range(8, 97, 8))
    for key in ("episode_return", "episode_length", "loss", "q_mean", "epsilon"):
        assert key in records[-1]
    assert records[0]["loss"] is None and records[-1]["loss"] is not None  # learns from 32
    assert sum(r["updates"] for r in records) == (96 - 32 + 2) // 2
    epsilons = [r["epsilon"] for r in records]
    assert epsilons == sorted(epsilons, reverse=True) and epsilons[0] < 1.0
    assert sorted(os.listdir(out / "checkpoints")) == ["32", "64", "96"]
    assert {"losses.png", "returns.png"} <= set(os.listdir(out / "plots"))
    result = json.loads((out / "eval.json").read_text())
    # Every pixel-probe game lasts 20 agent steps and scores the sum of its actions (0-3).
    assert result["lengths"] == [20, 20]
    assert all(0 <= r <= 60 and r == int(r) for r in result["returns"])
    # Videos from the probe's RGB twin: during training (chunk 6, env step 48) and at the end.
    assert sorted(os.listdir(out / "videos")) == ["step_48.mp4", "step_96.mp4"]


def test_dqn_evaluate_replays_the_final_eval_and_resume_continues(dqn_run, tmp_path, capsys):
    run, _, proc = dqn_run
    assert proc.returncode == 0, proc.stderr[-3000:]
    # A run without --policy-average-tau has no average to set aside: one line, exit 2.
    assert evaluate.main([str(run), "--trained-actor"]) == 2
    err = capsys.readouterr().err
    assert err == (
        f"error: --trained-actor: run_dir={str(run)!r} has no averaged policy "
        "(--policy-average-tau): its greedy policy is the trained one already\n"
    )
    out = tmp_path / "run"
    shutil.copytree(run, out)
    result = json.loads((out / "eval.json").read_text())
    # `jaxrl_hb.evaluate` replays the final eval exactly and films one game.
    video, frames = replay_final_eval(out, result)
    assert frames.shape == (video["length"] + 1, 84, 84, 3)  # first frame + one per step
    assert video["length"] == 20  # a whole pixel-probe game

    # Resume: params, replay, keys and counters come back; the host restarts its games.
    resumed = run_cli("--resume", str(out), "--total-steps", "128")
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    assert "resumed from the checkpoint at env step 96" in resumed.stderr
    steps = [r["env_step"] for r in _records(out)]
    assert steps == list(range(8, 129, 8))  # complete, nothing repeated
    assert sorted(os.listdir(out / "checkpoints"), key=int)[-1] == "128"


def test_dqn_on_real_breakout_films_ale_and_evaluate_replays_it(tmp_path):
    """The real env end to end: ALE Breakout trains, films through the RGB twin, and
    `jaxrl_hb.evaluate` repeats its final eval (same seeds, same games)."""
    out = tmp_path / "run"
    proc = run_cli(*DQN_TINY_BREAKOUT, "--seed", "5", "--video-every", "48", "--out", str(out))
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "2 breakout envs per lane" in proc.stderr
    assert [r["env_step"] for r in _records(out)] == list(range(8, 97, 8))
    result = json.loads((out / "eval.json").read_text())
    assert len(result["returns"]) == 2 and all(1 <= n <= 150 for n in result["lengths"])
    assert all(r >= 0 and r == int(r) for r in result["returns"])  # unclipped brick points
    assert sorted(os.listdir(out / "videos")) == ["step_48.mp4", "step_96.mp4"]
    video, frames = replay_final_eval(out, result)
    assert frames.shape == (video["length"] + 1, 210, 160, 3)  # first frame + one per step
    assert 1 <= video["length"] <= 150


DQN_BAD_INPUTS = [
    (
        ["--algo", "dqn", "--env", "hopper"],
        "env='hopper' is invalid: must be one of ('breakout', 'pixel-probe') or an ALE game",
    ),
    (
        ["--env", "breakout"],
        "env='breakout' is invalid: must be one of ('hopper', 'walker2d', 'halfcheetah', 'probe')",
    ),
    (["--algo", "dqn", "--train-frequency", "3"], "train-frequency=3"),
    (["--algo", "dqn", "--epsilon-end", "1.5"], "epsilon-end=1.5"),
    (["--algo", "dqn", "--lr", "0"], "lr=0.0"),
    (["--algo", "dqn", "--learning-starts", "40"], "learning-starts=40 is invalid"),
    (["--algo", "dqn", "--gamma", "0.99,1.5"], "gamma=1.5"),
    (["--algo", "dqn", "--tau", "0.1,0.2"], "--tau is a ddpg setting: --algo dqn does not use it"),
    (
        ["--algo", "dqn", "--memory-size", "10000000"],
        "memory-size=10000000: the run needs 65.9 GiB",
    ),
    (["--algo", "dqn", "--preset", "atari"], "preset='atari'"),
    (["--algo", "dqn", "--n-step", "0"], "n-step=0 is invalid: must be a positive integer"),
    (
        ["--algo", "dqn", "--preset", "data-efficient", "--learning-starts", "100"],
        "learning-starts=100 is invalid: must be >= 120 (one chunk of 8 env steps plus 28",
    ),
    (["--algo", "ddpg", "--dueling"], "--dueling is a dqn setting: --algo ddpg does not use it"),
    (["--algo", "dqn", "--head-width", "-8"], "head-width=-8 is invalid: must be 0 (the head"),
]


@pytest.mark.parametrize("argv, message", DQN_BAD_INPUTS)
def test_dqn_bad_input_is_one_line(argv, message, tmp_path, capsys, refuse_training):
    out = tmp_path / "never-created"
    code = main([*argv, "--out", str(out)])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1, err
    assert err.startswith("error: ") and message in err, err
    assert not out.exists()


def test_paper_preset_is_table_i():
    from jaxrl_hb.launch.cli import parse_config

    cfg = parse_config(["--algo", "dqn", "--preset", "paper"])
    assert (cfg.lr, cfg.gamma, cfg.explore_steps) == (2.5e-4, 0.99, 800_000)
    assert (cfg.epsilon_start, cfg.epsilon_end) == (1.0, 0.1)
    assert (cfg.memory_size, cfg.batch_size, cfg.double_dqn) == (200_000, 32, False)
    assert cfg.env == "breakout"


def test_data_efficient_preset_is_drq_epsilon():
    from jaxrl_hb.launch.cli import parse_config

    cfg = parse_config(["--algo", "dqn", "--preset", "data-efficient"])
    assert (cfg.n_step, cfg.dueling, cfg.augment, cfg.double_dqn) == (10, True, True, True)
    assert (cfg.train_frequency, cfg.target_update_every, cfg.updates_per_period) == (1, 1, 4)
    assert (cfg.epsilon_end, cfg.explore_steps, cfg.learning_starts) == (0.01, 5_000, 1_600)
    assert (cfg.lr, cfg.eval_epsilon, cfg.total_steps) == (1e-4, 0.001, 100_000)
    # The paper and nature presets keep one-step targets and plain heads.
    for preset in ("paper", "nature"):
        other = parse_config(["--algo", "dqn", "--preset", preset])
        assert (other.n_step, other.dueling, other.augment) == (1, False, False)


def test_an_averaged_q_network_run_also_evaluates_the_network_itself(tmp_path):
    """With --policy-average-tau the periodic evaluation plays the same pixel-probe games
    twice: by the average (eval_return) and by the trained network (eval_return_actor).
    Training is unchanged by the average, so the latter equals a plain run's eval_return,
    and `evaluate --trained-actor` replays the plain run's final games."""
    from helpers import DQN_TINY

    tiny = [*DQN_TINY, "--seed", "2", "--eval-every", "48", "--lr", "0.01"]
    assert main([*tiny, "--out", str(tmp_path / "plain")]) == 0
    assert main([*tiny, "--policy-average-tau", "0.05", "--out", str(tmp_path / "avg")]) == 0
    plain, averaged = (
        [r for r in _records(tmp_path / run) if "eval_return" in r] for run in ("plain", "avg")
    )
    assert [r["env_step"] for r in averaged] == [48, 96] == [r["env_step"] for r in plain]
    assert all("eval_return_actor" not in r for r in plain)
    assert [r["eval_return_actor"] for r in averaged] == [r["eval_return"] for r in plain]
    assert evaluate.main([str(tmp_path / "avg"), "--trained-actor", "--no-video"]) == 0
    played = tmp_path / "avg" / "evaluations" / "step_96_trained_actor" / "eval.json"
    games = lambda path: json.loads(path.read_text())["lanes"][0]["returns"]  # noqa: E731
    assert games(played) == json.loads((tmp_path / "plain" / "eval.json").read_text())["returns"]
