"""experiment.py's --seeds: a finished budget with fewer seeds than asked trains only the
missing ones and merges them with its kept record, which a rerun never replaces."""

import copy
import csv
import json
import os

import pytest

from experiments.runner.experiment import (
    SEEDS_MERGED_DIR,
    baseline_source,
    load_spec,
    merge_seeds,
    record_differences,
    run_argv,
    seeds_to_add,
)
from jaxrl_hb.analysis.aggregate import SUMMARY_FILE
from jaxrl_hb.launch.config import ConfigError, load_run_config
from jaxrl_hb.store import rundir
from jaxrl_hb.store.metrics import read_metrics

from helpers import kept_seeds, write_record_run

EXPERIMENTS = os.path.join(os.path.dirname(__file__), "..", "experiments")
DDPG_GAMMA = os.path.join(EXPERIMENTS, "ddpg_gamma")
GAMMAS = (0.99, 0.9, 0.8)


def _gamma_run(path, seeds: range):
    """A finished ddpg_gamma `long` record of `seeds`: lane (gamma g, seed s) evaluates
    to 1000 g + s, its final games average 1000 g + s + 0.5."""
    argv = run_argv(load_spec(DDPG_GAMMA), "long", "x", len(seeds), seeds.start)[:-2]
    lanes = [
        ({"seed": s, "gamma": g}, [1.0, 1000 * g + s], [1000 * g + s, 1000 * g + s + 1])
        for g in GAMMAS
        for s in seeds
    ]
    return write_record_run(path, argv, lanes)


def test_the_added_seeds_follow_the_kept_ones_in_the_launchers_lane_order(tmp_path):
    kept = _gamma_run(tmp_path / "kept", range(0, 3))
    added = _gamma_run(tmp_path / "added", range(3, 5))
    dest = merge_seeds(str(kept), str(added), str(tmp_path / SEEDS_MERGED_DIR))

    config = load_run_config(dest)
    assert (config.seed, config.seeds) == (0, 5)
    assert config.sweep == (("gamma", GAMMAS),)
    with open(os.path.join(dest, rundir.EVAL_FILE)) as f:
        entries = json.load(f)["lanes"]
    # grid points as swept, seeds innermost: the order `jaxrl_hb.run` gives a 5-seed sweep
    order = [(g, s) for g in GAMMAS for s in range(5)]
    assert [(e["gamma"], e["seed"]) for e in entries] == order
    assert [e["return_mean"] for e in entries] == [1000 * g + s + 0.5 for g, s in order]
    rows = read_metrics(os.path.join(dest, rundir.METRICS_FILE))
    assert sorted({r["lane"] for r in rows}) == list(range(15))
    for row in rows:  # each lane's rows are its own, under its new index
        assert order[row["lane"]] == (row["gamma"], row["seed"])
    with open(os.path.join(dest, SUMMARY_FILE)) as f:
        summary = list(csv.DictReader(f))
    assert [int(r["n_seeds"]) for r in summary] == [5, 5, 5]
    for row, g in zip(summary, GAMMAS, strict=True):
        assert float(row["final_return_mean"]) == pytest.approx(1000 * g + 2 + 0.5)


def test_seeds_that_do_not_continue_the_kept_ones_are_refused(tmp_path):
    kept = _gamma_run(tmp_path / "kept", range(0, 3))
    gap = _gamma_run(tmp_path / "gap", range(4, 5))  # seed 3 missing
    with pytest.raises(ConfigError, match=r"seeds 4..4\) does not continue .*seeds 0..2"):
        merge_seeds(str(kept), str(gap), str(tmp_path / SEEDS_MERGED_DIR))


def test_what_seeds_to_add_trains_for_each_kept_record(tmp_path):
    spec = load_spec(DDPG_GAMMA)  # its long budget has 3 seeds
    record = tmp_path / "long_run"
    assert seeds_to_add(str(record), spec, "long", 4) is None  # nothing kept: train 0..3
    _gamma_run(record, range(0, 3))
    assert record_differences(str(record), spec, "long") == []
    assert seeds_to_add(str(record), spec, "long", None) is None  # the budget's own: resume
    assert seeds_to_add(str(record), spec, "long", 5) == (3, 2)
    assert seeds_to_add(str(record), spec, "long", 3) == (3, 0)  # held already
    with pytest.raises(ConfigError, match="seeds=2 is fewer than the 3"):
        seeds_to_add(str(record), spec, "long", 2)
    fewer = copy.deepcopy(spec)
    fewer["budgets"]["long"]["seeds"] = 2  # seeds were added to the record before
    assert seeds_to_add(str(record), fewer, "long", None) == (3, 0)  # kept, not replaced
    more = copy.deepcopy(spec)
    more["budgets"]["long"]["seeds"] = 4  # the budget raised: only seed 3 trains
    assert seeds_to_add(str(record), more, "long", None) == (3, 1)
    changed = copy.deepcopy(spec)
    changed["budgets"]["long"]["flags"]["total_steps"] = 200000
    assert record_differences(str(record), changed, "long") == ["total_steps"]
    assert seeds_to_add(str(record), changed, "long", 5) is None  # another run: from 0


def test_added_seeds_of_a_reused_baseline_must_be_in_its_record():
    """dqn_gamma's long budget takes gamma=0.99 from dqn_baseline's kept long record,
    which holds seeds 0..last: seed `last` can be added to dqn_gamma, `last + 1` not yet."""
    folder = os.path.join(EXPERIMENTS, "dqn_gamma")
    spec = load_spec(folder)
    last = kept_seeds() - 1
    record = baseline_source(folder, spec, "long", run_argv(spec, "long", "out", 1, last))
    assert record.endswith(os.path.join("dqn_baseline", "figures", "long_run"))
    with pytest.raises(
        ConfigError,
        match=rf"has seeds 0..{last}, this budget needs {last}..{last + 1}; add them to it "
        rf"first: python experiments/dqn_baseline/run.py --budget long --seeds {last + 2}",
    ):
        baseline_source(folder, spec, "long", run_argv(spec, "long", "out", 2, last))


def test_a_bad_seed_count_gets_one_line_and_exit_2(capsys):
    from experiments.runner.experiment import main

    assert main(DDPG_GAMMA, ["--budget", "long", "--seeds", "0"]) == 2
    err = capsys.readouterr().err
    assert err == "error: seeds=0 is invalid: must be at least 1\n"
