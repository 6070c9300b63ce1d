"""verdict.py: each swept value's final return against the baseline's, and the claim's verdict."""

import json
import os

import pytest

from jaxrl_hb.aggregate import Group
from jaxrl_hb.config import ConfigError
from jaxrl_hb.verdict import experiment_verdict, group_evidence, judge, main, observed

BASE = {"low": 10.0, "high": 12.0}


@pytest.mark.parametrize(
    "low, high, seen",
    [(2.0, 9.9, "below"), (12.1, 20.0, "above"), (9.0, 10.0, "overlaps"), (11.0, 11.5, "overlaps")],
)
def test_observed_needs_disjoint_intervals(low, high, seen):
    assert observed({"low": low, "high": high}, BASE) == seen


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
        {"env_step": 100 * (i + 1), "lane": lane, "seed": seed, "gamma": gamma, "eval_return": r}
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
    assert (two["unit"], two["n"], two["mean"]) == ("seeds", 2, 5.0)
    assert 4.0 <= two["low"] <= 5.0 <= two["high"] <= 6.0
    assert (one["unit"], one["n"], one["mean"]) == ("games", 4, 4.0)
    assert 1.0 <= one["low"] < 4.0 < one["high"] <= 10.0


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
    assert lines[4].startswith("| gamma=0.99 (n=2 seeds) (baseline) | 10.5 (")
    assert lines[5].startswith("| gamma=0.9 (n=2 seeds) | 2.5 (") and "**confirmed**" in lines[5]
    assert lines[6].startswith("| gamma=0.8 (n=2 seeds) | 10.5 (") and "**open**" in lines[6]


def test_verdict_refuses_bad_expectations_and_has_none_without_a_sweep(tmp_path, capsys):
    run = _run(tmp_path, {0.99: [1.0], 0.9: [2.0]})
    with pytest.raises(ConfigError, match="paper.expects='worse' is invalid"):
        experiment_verdict(_experiment(tmp_path, [None, "worse", None]), "long", run)
    folder = str(tmp_path / "exp")
    spec = json.loads(open(os.path.join(folder, "experiment.json")).read())
    spec["paper"]["expects"] = [None, "below"]
    open(os.path.join(folder, "experiment.json"), "w").write(json.dumps(spec))
    with pytest.raises(ConfigError, match="paper.expects has 2 entries for 3 values of gamma"):
        experiment_verdict(folder, "long", run)
    spec["paper"]["expects"] = [None, "below", None]
    open(os.path.join(folder, "experiment.json"), "w").write(json.dumps(spec))
    assert main([folder, "--run-dir", str(tmp_path / "missing")]) == 2
    assert "missing' is not a directory" in capsys.readouterr().err
    spec["paper"]["expects"], spec["sweep"] = [], {}
    open(os.path.join(folder, "experiment.json"), "w").write(json.dumps(spec))
    assert experiment_verdict(folder, "long", run) is None
