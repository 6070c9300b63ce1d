"""The repository's scripts run as the docs write them (`python benchmarks/learning.py`,
`python experiments/<name>/run.py`) from any directory, without PYTHONPATH, and refuse
bad input in one line before they train or touch a result."""

import json
import os
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def run_script(path: str, *args: str, cwd) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    cmd = [sys.executable, os.path.join(ROOT, path), *args]
    return subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=300)


def one_line_error(proc: subprocess.CompletedProcess) -> str:
    err = proc.stderr.strip()
    assert proc.returncode == 2 and len(err.splitlines()) == 1, (proc.returncode, err)
    assert err.startswith("error: "), err
    return err


def test_an_experiment_script_runs_from_outside_the_repository(tmp_path):
    proc = run_script("experiments/dqn_memory/run.py", "--help", cwd=tmp_path)
    assert proc.returncode == 0 and "--budget" in proc.stdout, proc.stderr
    err = one_line_error(run_script("experiments/run_all.py", "--budget", "huge", cwd=tmp_path))
    assert "invalid choice: 'huge'" in err


@pytest.mark.parametrize(
    "args, message",
    [
        (["--name", "finished", "--seeds", "0"], "seeds=0 is invalid: must be a positive integer"),
        (["--name", "new", "--total-steps", "-1"], "total-steps=-1 is invalid"),
        (["--name", "new", "--gamma", "2"], "gamma=2.0 is invalid: must be in (0, 1]"),
        (["--name", "new", "--resume"], "resume='benchmarks/results/learning_ddpg/new'"),
        (["--name", "finished", "--resume", "--seeds", "2"], "not --seeds"),
        (["--name", "new", "--summarize"], "holds no run to summarize"),
    ],
)
def test_the_learning_benchmark_refuses_bad_flags_and_keeps_the_finished_summary(
    args, message, tmp_path
):
    results = tmp_path / "benchmarks" / "results"
    (results / "learning_ddpg" / "finished").mkdir(parents=True)
    (results / "learning_ddpg" / "finished" / "config.json").write_text("{}")
    summary = results / "learning_ddpg_finished.json"
    summary.write_text('{"kept": true}')
    err = one_line_error(run_script("benchmarks/learning.py", *args, cwd=tmp_path))
    assert message in err, err
    assert summary.read_text() == '{"kept": true}'
    kept = ["learning_ddpg", "learning_ddpg_finished.json"]
    assert sorted(p.name for p in results.iterdir()) == kept
    assert os.listdir(results / "learning_ddpg") == ["finished"]  # no .log, no new run


def test_the_learning_benchmark_passes_a_run_flag_that_starts_like_its_own_on_to_the_run():
    # `--seed` is a prefix of the benchmark's `--seeds`: read as an abbreviation it would
    # set the lane count and train seed 0 instead of the seed asked for.
    from benchmarks import learning

    args, extra = learning.build_parser().parse_known_args(
        ["--algo", "dqn", "--name", "s1", "--seeds", "1", "--seed", "1"]
    )
    assert args.seeds == 1 and extra == ["--seed", "1"]
    run_args = learning.training_args(args, extra, "runs/s1")
    assert run_args[run_args.index("--seeds") + 1] == "1"
    assert run_args[-2:] == ["--seed", "1"]


def test_a_shipped_agent_s_command_names_only_what_differs_from_its_preset_on_its_env():
    sys.path.insert(0, os.path.join(ROOT, "scripts"))
    try:
        from ship_pretrained import training_command
    finally:
        sys.path.remove(os.path.join(ROOT, "scripts"))
    from jaxrl_hb.launch.config import from_preset, to_json_dict

    config = to_json_dict(
        from_preset("default", algo="ddpg", env="halfcheetah", seed=1, actor_average_tau=0.01)
    )
    config = json.loads(json.dumps(config))  # as a manifest holds it
    assert config["physics"] == "euler-4iter"  # HalfCheetah's own default: no flag
    head = (
        "python -m jaxrl_hb.run --algo ddpg --env halfcheetah --preset default "
        f"--total-steps {config['total_steps']} --seed 1"
    )
    assert training_command(config) == f"{head} --actor-average-tau 0.01"
    # A manifest from before a setting existed: its run had the setting's default (0.0),
    # which differs from the preset's now, so the command names it.
    del config["actor_average_tau"]
    assert from_preset("default", algo="ddpg").actor_average_tau == 0.001
    assert training_command(config) == f"{head} --actor-average-tau 0.0"
