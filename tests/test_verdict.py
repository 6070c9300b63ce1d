"""verdict.py: each swept value's final (or late) return against the baseline's, and the
claim's verdict."""

import json
import math
import os
import shutil

import pytest
from scipy import stats

from experiments.runner.experiment import SECOND_READING, experiment_verdict, load_spec, main
from experiments.runner.verdict import (
    difference,
    evidence_of,
    group_evidence,
    judge,
    observed,
    source_evidence,
    summary_evidence,
)
from jaxrl_hb.analysis.aggregate import Group
from jaxrl_hb.launch.config import ConfigError


@pytest.mark.parametrize(
    "low, high, seen",
    [(-9.0, -0.1, "below"), (0.1, 20.0, "above"), (-1.0, 0.0, "overlaps"), (-1.0, 2.0, "overlaps")],
)
def test_observed_needs_an_interval_of_the_difference_that_excludes_zero(low, high, seen):
    assert observed(low, high) == seen


def test_difference_is_welchs_interval():
    value = evidence_of({"gamma": 0.9}, [1.0, 2.0, 3.0], "seeds")
    baseline = evidence_of({"gamma": 0.99}, [4.0, 6.0, 8.0, 5.0], "seeds")
    diff, low, high = difference(value, baseline)
    reference = stats.ttest_ind(value["sample"], baseline["sample"], equal_var=False)
    assert diff == pytest.approx(2.0 - 5.75)
    assert (low, high) == pytest.approx(tuple(reference.confidence_interval(0.95)))
    # One value has no spread to test with: never separated.
    single = evidence_of({"gamma": 0.8}, [100.0], "seeds")
    assert (single["low"], single["high"]) == (-math.inf, math.inf)
    assert difference(single, baseline)[1:] == (-math.inf, math.inf)
    # Constant samples: the difference is exact.
    assert difference(
        evidence_of({}, [2.0, 2.0], "seeds"), evidence_of({}, [1.0, 1.0], "seeds")
    ) == (
        1.0,
        1.0,
        1.0,
    )


@pytest.mark.parametrize(
    "expected, seen, verdict",
    [
        ("below", "below", "confirmed"),
        ("below", "above", "refuted"),
        ("below", "overlaps", "open"),
        ("above", "above", "confirmed"),
        ("same", "overlaps", "consistent"),
        ("same", "below", "refuted"),
        (None, "below", "-"),
    ],
)
def test_judge(expected, seen, verdict):
    assert judge(expected, seen) == verdict


def _rows(lane, seed, gamma, evals):
    return [
        {"env_step": 100 * (i + 1), "eval_return": r, "lane": lane, "seed": seed, "gamma": gamma}
        for i, r in enumerate(evals)
    ]


def test_evidence_uses_seeds_when_there_are_two_else_the_games():
    by_lane = {0: _rows(0, 0, 0.99, [1.0, 4.0]), 1: _rows(1, 1, 0.99, [1.0, 6.0])}
    by_lane[2] = _rows(2, 0, 0.9, [0.0, 7.0])
    groups = [Group({"gamma": 0.99}, (0, 1), (0, 1)), Group({"gamma": 0.9}, (2,), (0,))]
    games = [1.0, 2.0, 3.0, 10.0]
    eval_data = {"lanes": [{"seed": 0, "gamma": 0.9, "return_mean": 4.0, "returns": games}]}
    two, one = group_evidence(groups, by_lane, eval_data)
    # No eval.json entry for 0.99: its seeds' last periodic evaluations, 4 and 6.
    assert (two["label"], two["unit"], two["sample"].tolist()) == ("gamma=0.99", "seeds", [4, 6])
    t_interval = stats.t.interval(0.95, 1, loc=5.0, scale=1.0)  # sd sqrt(2) / sqrt(2)
    assert (two["low"], two["high"]) == pytest.approx(t_interval)
    assert (one["unit"], one["n"], one["mean"]) == ("games", 4, 4.0)


def test_summary_evidence_reads_the_seeds_finals(tmp_path):
    path = tmp_path / "summary.csv"
    path.write_text(
        "memory_size,n_seeds,final_return_mean,ci_low,ci_high,source,final_seed0,final_seed1\n"
        "60000,2,1.5,1.0,2.0,eval.json,1.0,2.0\n"
        "4000,1,3.0,3.0,3.0,eval.json,3.0,\n"
    )
    big, small = summary_evidence(str(path))
    assert (big["values"], big["sample"].tolist(), big["n"]) == ({"memory_size": 60000}, [1, 2], 2)
    assert (small["values"], small["sample"].tolist()) == ({"memory_size": 4000}, [3.0])


def _experiment(tmp_path, expects):
    folder = tmp_path / "exp"
    folder.mkdir()
    budgets = {b: {"seeds": 2, "flags": {}} for b in ("smoke", "cpu", "long", "paper")}
    spec = {
        "title": "t",
        "algo": "dqn",
        "preset": "default",
        "sweep": {"gamma": [0.99, 0.9, 0.8]},
        "paper": {"claim": "0.9 and 0.8 fail", "returns": [None] * 3, "expects": expects},
        "budgets": budgets,
    }
    (folder / "experiment.json").write_text(json.dumps(spec))
    return str(folder)


def _run(tmp_path, finals: dict):
    """A run directory (metrics and eval.json, no config) whose lanes of each gamma end at
    the given final greedy returns; lanes listed in the order given."""
    run = tmp_path / "run"
    run.mkdir()
    records, entries, lane = [], [], 0
    for gamma, values in finals.items():
        for seed, value in enumerate(values):
            records += _rows(lane, seed, gamma, [0.0, value])
            entries.append({"seed": seed, "gamma": gamma, "return_mean": value, "returns": [value]})
            lane += 1
    (run / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in records))
    (run / "eval.json").write_text(json.dumps({"env_steps": 200, "lanes": entries}))
    return str(run)


def test_verdict_table_orders_groups_as_the_paper_and_judges_each(tmp_path):
    folder = _experiment(tmp_path, [None, "below", "below"])
    # Lanes of 0.8 first: the baseline is still the paper's first value, 0.99.
    run = _run(tmp_path, {0.8: [9.0, 12.0], 0.99: [10.0, 11.0], 0.9: [2.0, 3.0]})
    table = experiment_verdict(folder, "long", run)
    lines = table.splitlines()
    assert lines[0] == "The paper: 0.9 and 0.8 fail."
    assert lines[4].startswith("| gamma=0.99 (baseline) | 10.5 (") and "| 2 seeds |" in lines[4]
    # 0.9 - 0.99 = -8 with Welch's half-width t(0.975, df 2) * 0.707 = 3.04: below.
    assert lines[5].startswith("| gamma=0.9 | 2.5 (") and "| -8.0 (-11.0 to -5.0) |" in lines[5]
    assert lines[5].endswith("| below | below | **confirmed** |")
    assert lines[6].startswith("| gamma=0.8 | 10.5 (") and lines[6].endswith(
        "| overlaps | **open** |"
    )


def test_verdict_refuses_bad_expectations_and_has_none_without_a_sweep(tmp_path, capsys):
    run = _run(tmp_path, {0.99: [1.0], 0.9: [2.0]})
    with pytest.raises(ConfigError, match="paper.expects='worse' is invalid"):
        experiment_verdict(_experiment(tmp_path, [None, "worse", None]), "long", run)
    # Refused on loading the spec, i.e. before an experiment trains.
    with pytest.raises(ConfigError, match="paper.expects='worse' is invalid"):
        load_spec(str(tmp_path / "exp"))
    folder = str(tmp_path / "exp")
    spec = json.loads(open(os.path.join(folder, "experiment.json")).read())
    spec["paper"]["expects"] = [None, "below"]
    open(os.path.join(folder, "experiment.json"), "w").write(json.dumps(spec))
    with pytest.raises(ConfigError, match="paper.expects has 2 entries for 3 values of gamma"):
        experiment_verdict(folder, "long", run)
    spec["paper"]["expects"] = [None, "below", None]
    open(os.path.join(folder, "experiment.json"), "w").write(json.dumps(spec))
    # The CLI reads the kept record, else the summary: with neither, a one-line error.
    assert main(folder, ["--budget", "long", "--verdict"]) == 2
    assert "long_summary.csv' does not exist" in capsys.readouterr().err
    os.makedirs(os.path.join(folder, "figures"))
    shutil.copytree(run, os.path.join(folder, "figures", "long_run"))
    assert main(folder, ["--budget", "long", "--verdict"]) == 0
    assert "| gamma=0.9 | 2.0 (no interval: 1 value) |" in capsys.readouterr().out
    spec["paper"]["expects"], spec["sweep"] = [], {}
    open(os.path.join(folder, "experiment.json"), "w").write(json.dumps(spec))
    assert experiment_verdict(folder, "long", run) is None


def _late_run(tmp_path):
    """A run (no config.json) of gamma 0.99 on seeds 0 and 1 and 0.9 on seed 0, each lane
    evaluated at steps 100..600: seed s of 0.99 scores 10 s + step / 100, 0.9 step / 100,
    and a final eval.json where every lane ends at 0 (the dip the late reading is for)."""
    run = tmp_path / "late"
    run.mkdir()
    lanes = [(0, 0.99), (1, 0.99), (0, 0.9)]
    records, entries = [], []
    for lane, (seed, gamma) in enumerate(lanes):
        offset = 10.0 * seed if gamma == 0.99 else -100.0
        records += _rows(lane, seed, gamma, [offset + s for s in range(1, 7)])
        entries.append({"seed": seed, "gamma": gamma, "return_mean": 0.0, "returns": [0.0, 0.0]})
    (run / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in records))
    (run / "eval.json").write_text(json.dumps({"env_steps": 600, "lanes": entries}))
    return str(run)


def test_late_reading_means_each_seeds_evaluations_after_two_thirds(tmp_path):
    run = _late_run(tmp_path)
    base, single = source_evidence(run, "late")
    # Late means after step 400 (2/3 of the last step, 600): evaluations at 500 and 600.
    assert (base["unit"], base["sample"].tolist()) == ("seeds", [5.5, 15.5])
    # One seed: its late evaluations themselves, named so.
    assert (single["unit"], single["sample"].tolist()) == ("late evaluations", [-95.0, -94.0])
    # The final reading of the same run: the eval.json games of 0.9's one seed.
    final_base, final_single = source_evidence(run, "final")
    assert final_base["sample"].tolist() == [0.0, 0.0] and final_single["unit"] == "games"
    with pytest.raises(ConfigError, match="verdict_reading='best' is invalid"):
        source_evidence(run, "best")
    with pytest.raises(ConfigError, match="the late reading needs the run's metrics"):
        source_evidence(str(tmp_path / "summary.csv"), "late")


def test_verdict_puts_the_pre_set_reading_first_and_the_other_after(tmp_path):
    folder = _experiment(tmp_path, [None, "below", None])
    run = _late_run(tmp_path)
    final_first = experiment_verdict(folder, "long", run)
    primary, second = final_first.split(f"\n\n{SECOND_READING} (late, not this budget's")
    assert "| final greedy return (95% t interval) |" in primary
    # The finals are all 0: no difference; the late reading tells 0.9 apart.
    assert primary.splitlines()[-1].endswith("| below | overlaps | **open** |")
    assert "| late greedy return (95% t interval) |" in second
    assert second.splitlines()[-1].endswith("| below | below | **confirmed** |")
    assert "The paper:" not in second  # the claim heads the whole verdict once
    spec_path = os.path.join(folder, "experiment.json")
    spec = json.loads(open(spec_path).read())
    spec["budgets"]["long"]["verdict_reading"] = "late"
    open(spec_path, "w").write(json.dumps(spec))
    late_first = experiment_verdict(folder, "long", run)
    assert late_first.splitlines()[2].startswith("| swept value | late greedy return")
    assert f"{SECOND_READING} (final, not this budget's pre-set reading):" in late_first
    # A bad reading is refused on loading the spec, before anything trains.
    spec["budgets"]["paper"]["verdict_reading"] = "best"
    open(spec_path, "w").write(json.dumps(spec))
    with pytest.raises(ConfigError, match="budgets.paper.verdict_reading='best' is invalid"):
        load_spec(folder)
