"""experiment.py's baseline_from: a budget whose baseline value is exactly another
experiment's finished run takes those lanes from its kept record instead of training them."""

import copy
import json
import os
import shutil

import pytest

from experiments.runner.experiment import (
    MERGED_DIR,
    SECOND_READING,
    baseline_source,
    budget_plan,
    config_differences,
    experiment_verdict,
    load_spec,
    merge_baseline,
    run_argv,
)
from jaxrl_hb.analysis.aggregate import SUMMARY_FILE
from jaxrl_hb.launch import cli
from jaxrl_hb.launch.config import ConfigError, load_run_config
from jaxrl_hb.store import rundir
from jaxrl_hb.store.metrics import read_metrics

from helpers import kept_seeds, write_record_run

EXPERIMENTS = os.path.join(os.path.dirname(__file__), "..", "experiments")
GAMMA = os.path.join(EXPERIMENTS, "dqn_gamma")


def test_the_reused_value_is_not_trained_but_stays_in_the_budget_sweep():
    spec = load_spec(GAMMA)
    argv = run_argv(spec, "long", "out")
    assert argv[argv.index("--gamma") + 1] == "0.9,0.8"
    assert budget_plan(spec, "long")[2] == {"gamma": [0.99, 0.9, 0.8]}
    # the committed dqn_baseline long run is this sweep's gamma=0.99 lane, field by field
    record = baseline_source(GAMMA, spec, "long", argv)
    assert record.endswith(os.path.join("dqn_baseline", "figures", "long_run"))
    memory = os.path.join(EXPERIMENTS, "dqn_memory")
    memory_argv = run_argv(load_spec(memory), "long", "out")
    assert memory_argv[memory_argv.index("--memory-size") + 1] == "25000,5000"
    assert baseline_source(memory, load_spec(memory), "long", memory_argv) == record
    with pytest.raises(ConfigError, match=r"differs in gamma\)"):
        baseline_source(memory, load_spec(memory), "long", argv)  # gamma's lanes are not it


def test_a_baseline_of_other_settings_or_none_at_all_is_refused_before_training(tmp_path):
    spec = load_spec(GAMMA)
    changed = copy.deepcopy(spec)
    changed["budgets"]["long"]["flags"]["total_steps"] = 50000
    with pytest.raises(
        ConfigError,
        match=r"its long run is not this sweep's gamma=0.99 lane .*differs in total_steps\)",
    ):
        baseline_source(GAMMA, changed, "long", run_argv(changed, "long", "out"))
    held = kept_seeds()
    more_seeds = copy.deepcopy(spec)
    more_seeds["budgets"]["long"]["seeds"] = held + 1  # one more than the kept run has
    with pytest.raises(ConfigError, match=f"has seeds 0..{held - 1}, this budget needs 0..{held}"):
        baseline_source(GAMMA, more_seeds, "long", run_argv(more_seeds, "long", "out"))
    elsewhere = tmp_path / "dqn_gamma"  # an experiment whose sibling dqn_baseline never ran
    elsewhere.mkdir()
    with pytest.raises(ConfigError, match="holds no finished run; run experiments/dqn_baseline"):
        baseline_source(str(elsewhere), spec, "long", run_argv(spec, "long", "out"))


def test_config_differences_names_each_differing_field_outside_the_ignored_ones():
    base, _, _ = cli.parse_args(["--algo", "dqn", "--out", "a"])
    other, _, _ = cli.parse_args(
        ["--algo", "dqn", "--gamma", "0.9", "--seeds", "2"] + ["--out", "b"]
    )
    assert config_differences(base, base) == []
    # where a run is written never counts
    assert sorted(config_differences(base, other)) == ["gamma", "seeds"]
    assert config_differences(base, other, ignore=("seeds",)) == ["gamma"]
    assert config_differences(other, base, ignore=("seeds", "gamma")) == []


def test_a_preset_s_name_does_not_count_only_its_settings_do():
    """A run recorded under the preset name its settings had then (DDPG's former
    `default`s, now `crossq128` and `crossq128-avg`) equals a run of the renamed preset;
    the current `default`, at two updates per env step through a slower average, does
    not."""
    former, _, _ = cli.parse_args(
        ["--algo", "ddpg", "--preset", "default", "--actor-average-tau", "0"]
        + ["--update-ratio", "1", "--total-steps", "150000"]
    )
    renamed, _, _ = cli.parse_args(["--algo", "ddpg", "--preset", "crossq128"])
    averaged, _, _ = cli.parse_args(["--algo", "ddpg", "--preset", "crossq128-avg"])
    current, _, _ = cli.parse_args(["--algo", "ddpg", "--preset", "default"])
    assert (former.preset, renamed.preset) == ("default", "crossq128")
    assert config_differences(former, renamed) == []
    assert sorted(config_differences(current, averaged)) == [
        "actor_average_tau",
        "total_steps",
        "update_ratio",
    ]
    assert (current.actor_average_tau, averaged.actor_average_tau) == (0.001, 0.005)
    assert sorted(config_differences(current, renamed)) == [
        "actor_average_tau",
        "total_steps",
        "update_ratio",
    ]
    assert (current.updates_per_step, averaged.updates_per_step) == (24, 12)  # 12 envs


def test_merge_puts_the_kept_baseline_lanes_first_and_draws_the_whole_sweep(tmp_path):
    spec = load_spec(GAMMA)
    common = ["--algo", "dqn", "--preset", "data-efficient", "--total-steps", "300"]
    kept = write_record_run(
        tmp_path / "kept",
        common + ["--seeds", "2"],
        [
            ({"seed": 0}, [1.0, 5.0, 9.0], [8.0, 9.0, 10.0, 9.0]),
            ({"seed": 1}, [2.0] * 3, [4.0] * 4),
        ],
    )
    trained = write_record_run(
        tmp_path / "trained",
        common + ["--seeds", "1", "--gamma", "0.9,0.8"],
        [
            ({"seed": 0, "gamma": 0.9}, [0.0, 1.0, 2.0], [1.0, 2.0, 3.0, 2.0]),
            ({"seed": 0, "gamma": 0.8}, [0.0, 0.0, 1.0], [1.0] * 4),
        ],
    )
    dest = merge_baseline(str(kept), spec, "long", str(trained), str(tmp_path / MERGED_DIR))

    assert load_run_config(dest).sweep == (("gamma", (0.99, 0.9, 0.8)),)
    rows = read_metrics(os.path.join(dest, rundir.METRICS_FILE))
    by_lane = {lane: [r for r in rows if r["lane"] == lane] for lane in (0, 1, 2)}
    assert len(rows) == 9  # seed 1 of the kept run is not this 1-seed budget's
    assert [r["eval_return"] for r in by_lane[0]] == [1.0, 5.0, 9.0]
    assert {(r["seed"], r["gamma"]) for r in by_lane[0]} == {(0, 0.99)}
    assert [r["gamma"] for r in by_lane[1] + by_lane[2]] == [0.9] * 3 + [0.8] * 3
    with open(os.path.join(dest, rundir.EVAL_FILE)) as f:
        merged_eval = json.load(f)
    assert [(e["seed"], e["gamma"], e["return_mean"]) for e in merged_eval["lanes"]] == [
        (0, 0.99, 9.0),
        (0, 0.9, 2.0),
        (0, 0.8, 1.0),
    ]
    assert merged_eval["return_mean"] == pytest.approx(4.0)  # the 12 games pooled
    with open(os.path.join(dest, SUMMARY_FILE)) as f:
        summary = f.read()
    assert "gamma" in summary.splitlines()[0] and len(summary.splitlines()) == 4
    for plot in ("aggregate_return.png", "aggregate_loss.png"):
        assert os.path.getsize(os.path.join(dest, rundir.PLOTS_DIR, plot)) > 0
    # the verdict sets 0.9 and 0.8 against the reused 0.99, over the final games
    table = experiment_verdict(GAMMA, "long", dest).split(SECOND_READING)[0]
    lines = [line for line in table.splitlines() if line.startswith("| gamma=")]
    assert [line.split("|")[1].strip() for line in lines] == [
        "gamma=0.99 (baseline)",
        "gamma=0.9",
        "gamma=0.8",
    ]
    assert "9.0" in lines[0] and "-7.0" in lines[1] and "**confirmed**" in lines[2]


def test_a_sweep_reuses_the_matching_lanes_of_another_sweep(tmp_path):
    """ddpg_memory's baseline (memory 60k, gamma 0.99) is ddpg_gamma's gamma=0.99 lanes."""
    experiments = tmp_path / "experiments"
    memory = experiments / "ddpg_memory"
    shutil.copytree(os.path.join(EXPERIMENTS, "ddpg_memory"), memory)
    spec = load_spec(str(memory))
    gamma_argv = run_argv(load_spec(os.path.join(EXPERIMENTS, "ddpg_gamma")), "long", "x")[:-2]
    finals = {0.99: 3000.0, 0.9: 2000.0, 0.8: 1000.0}
    kept = write_record_run(
        experiments / "ddpg_gamma" / "figures" / "long_run",
        gamma_argv,
        [
            ({"seed": s, "gamma": g}, [g, finals[g] + s], [finals[g] + s])
            for g in finals
            for s in range(3)
        ],
    )
    argv = run_argv(spec, "long", "x")
    assert baseline_source(str(memory), spec, "long", argv) == str(kept)
    trained = write_record_run(
        tmp_path / "trained",
        argv[:-2],
        [
            ({"seed": s, "memory_size": m}, [1.0, m / 10], [m / 10])
            for m in (6000, 600)
            for s in range(3)
        ],
    )
    dest = merge_baseline(str(kept), spec, "long", str(trained), str(tmp_path / MERGED_DIR))
    with open(os.path.join(dest, rundir.EVAL_FILE)) as f:
        lanes = json.load(f)["lanes"]
    assert [(e["memory_size"], e["seed"], e["return_mean"]) for e in lanes] == [
        (60000, 0, 3000.0),
        (60000, 1, 3001.0),
        (60000, 2, 3002.0),
        *[(m, s, m / 10) for m in (6000, 600) for s in range(3)],
    ]
    rows = read_metrics(os.path.join(dest, rundir.METRICS_FILE))
    assert {(r["lane"], r["gamma"]) for r in rows if r["lane"] < 3} == {
        (0, 0.99),
        (1, 0.99),
        (2, 0.99),
    }
    assert sorted({r["lane"] for r in rows}) == list(range(9))
    # a ddpg_gamma run of another memory size is not ddpg_memory's baseline
    with open(kept / rundir.CONFIG_FILE) as f:
        config = json.load(f)
    config["memory_size"] = 1_000_000
    with open(kept / rundir.CONFIG_FILE, "w") as f:
        json.dump(config, f)
    with pytest.raises(ConfigError, match=r"differs in memory_size\)"):
        baseline_source(str(memory), spec, "long", argv)


def test_a_one_value_remainder_is_tagged_with_its_config_value(tmp_path):
    """dqn_exploration at the paper budget trains only 600k (a plain 3-seed run whose
    rows carry no explore_steps) beside dqn_baseline's 800k."""
    spec = load_spec(os.path.join(EXPERIMENTS, "dqn_exploration"))
    argv = run_argv(spec, "paper", "x")[:-2]
    assert argv[argv.index("--explore-steps") + 1] == "600000"
    common = ["--algo", "dqn", "--preset", "paper", "--seeds", "3", "--total-steps", "300"]
    kept = write_record_run(
        tmp_path / "kept", common, [({"seed": s}, [1.0], [2.0 + s]) for s in range(3)]
    )
    trained = write_record_run(
        tmp_path / "trained", argv, [({"seed": s}, [0.0], [1.0]) for s in range(3)]
    )
    dest = merge_baseline(str(kept), spec, "paper", str(trained), str(tmp_path / MERGED_DIR))
    rows = read_metrics(os.path.join(dest, rundir.METRICS_FILE))
    assert [(r["lane"], r["explore_steps"]) for r in rows] == [
        (lane, 800_000 if lane < 3 else 600_000) for lane in range(6)
    ]
    table = experiment_verdict(os.path.join(EXPERIMENTS, "dqn_exploration"), "paper", dest)
    assert "explore_steps=600000" in table and "3 seeds" in table
