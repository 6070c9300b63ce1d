"""benchmarks/paired_evals.py (two runs of the same training, their evaluations paired) and
benchmarks/compare_runs.py (runs of different settings, seeds pooled per setting)."""

import json

import pytest
from scipy import stats

from benchmarks import common, paired_evals


def write_run(path, evals: dict[int, list[float]], loss=1.0, actor_evals=None):
    """A run directory with one record per lane per step: equal training fields (but
    `loss`), the given eval_return per lane (and eval_return_actor from actor_evals)."""
    path.mkdir()
    with open(path / "metrics.jsonl", "w") as f:
        for step, values in evals.items():
            for lane, value in enumerate(values):
                record = dict(env_step=step, lane=lane, episodes=3, episode_return=10.0 * lane)
                record.update(episode_length=100.0, updates=step, critic_loss=loss)
                record["eval_return"] = value
                if actor_evals is not None:
                    record["eval_return_actor"] = actor_evals[step][lane]
                f.write(json.dumps(record) + "\n")
    return str(path)


# a went on to 400, where lane 0 dips again: read only at the steps both evaluated
EVALS_A = {100: [1000.0, 900.0], 200: [3000.0, 1000.0], 300: [1500.0, 1000.0], 400: [9.0, 1.0]}
EVALS_B = {100: [1100.0, 950.0], 200: [2900.0, 1000.0], 300: [2800.0, 990.0]}


def test_dips_are_below_the_fraction_of_the_lanes_best_after_the_step():
    evals = {100: 1000.0, 200: 3000.0, 300: 1500.0, 400: 1900.0}
    assert paired_evals.dips(evals, after=150, fraction=0.6) == [300]
    assert paired_evals.dips(evals, after=350, fraction=0.6) == []
    assert paired_evals.dips(evals, after=0, fraction=0.7) == [100, 300, 400]


def test_a_table_prints_whole_numbers_once_any_return_reaches_100(tmp_path, monkeypatch, capsys):
    """One rule per table: Hopper's early returns below 100 print whole like its later
    ones; a table of game scores all below 100 prints one decimal."""
    monkeypatch.setattr(common, "RESULTS_DIR", str(tmp_path / "results"))
    hopper = write_run(tmp_path / "hopper", {100: [96.04, 12.5], 200: [3142.7, 99.96]})
    assert paired_evals.main([hopper, hopper, "--after", "0", "--name", "t"]) == 0
    out = capsys.readouterr().out
    assert "| 100 | 96, 96 | 12, 12 | 54 | 54 |" in out
    assert "| 200 | 3143, 3143 | 100, 100 | 1621 | 1621 |" in out
    breakout = write_run(tmp_path / "breakout", {100: [5.94, -20.7], 200: [19.35, 99.96]})
    assert paired_evals.main([breakout, breakout, "--after", "0", "--name", "t"]) == 0
    out = capsys.readouterr().out
    assert "| 100 | 5.9, 5.9 | -20.7, -20.7 | -7.4 | -7.4 |" in out
    assert "| 200 | 19.4, 19.4 | 100.0, 100.0 | 59.7 | 59.7 |" in out


def test_paired_runs_print_side_by_side_and_count_dips(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(common, "RESULTS_DIR", str(tmp_path / "results"))
    a = write_run(tmp_path / "a", EVALS_A)
    b = write_run(tmp_path / "b", EVALS_B)
    assert paired_evals.main([a, b, "--after", "150", "--name", "t"]) == 0
    out = capsys.readouterr().out
    assert "training records equal in every lane [0, 1] to env step 300" in out
    assert "| 300 | 1500, 2800 | 1000, 990 | 1250 | 1895 |" in out
    assert "a: 1 evaluation after 150 below 60%" in out  # lane 0 at 300: 1500 < 1800
    assert "b: 0 evaluations after 150" in out
    result = json.loads((tmp_path / "results" / "t.json").read_text())
    assert result["a"]["dips"] == {"0": [300], "1": []}
    assert result["b"]["mean_after"] == pytest.approx((2900 + 1000 + 2800 + 990) / 4)


def test_one_run_pairs_its_trained_actor_with_its_average(tmp_path, monkeypatch, capsys):
    """One run holding both evaluations: a is its trained actor, b its averaged actor."""
    monkeypatch.setattr(common, "RESULTS_DIR", str(tmp_path / "results"))
    run = write_run(tmp_path / "avg", EVALS_B, actor_evals=EVALS_A)
    assert paired_evals.main([run, "--after", "150", "--name", "t"]) == 0
    out = capsys.readouterr().out
    assert f"a: {run}, the trained actor\nb: {run}, its average" in out
    assert "| 300 | 1500, 2800 | 1000, 990 | 1250 | 1895 |" in out  # as the two runs above
    assert "a: 1 evaluation after 150 below 60%" in out
    result = json.loads((tmp_path / "results" / "t.json").read_text())
    assert result["runs"] == [run]
    assert result["keys"] == {"a": "eval_return_actor", "b": "eval_return"}
    assert result["a"]["dips"] == {"0": [300], "1": []}


def test_one_run_without_the_actors_evaluation_is_refused(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(common, "RESULTS_DIR", str(tmp_path / "results"))
    run = write_run(tmp_path / "plain", EVALS_A)
    with pytest.raises(SystemExit) as exit_info:
        paired_evals.main([run, "--name", "t"])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "no evaluation of a trained actor" in err, err
    assert not (tmp_path / "results").exists()


def test_runs_that_trained_differently_are_not_paired(tmp_path, capsys):
    a = write_run(tmp_path / "a", EVALS_A)
    b = write_run(tmp_path / "b", EVALS_B, loss=2.0)
    assert paired_evals.main([a, b]) == 1
    assert "trained different agents: lane 0, env step 100, critic_loss" in capsys.readouterr().out


def test_dqn_runs_whose_td_loss_differs_are_not_paired(tmp_path, capsys):
    """DQN's records carry `loss` and `q_mean` in place of DDPG's critic_loss."""
    runs = {}
    for name, late_loss in (("a", 0.5), ("b", 0.25)):
        runs[name] = write_run(tmp_path / name, EVALS_B)
        metrics = tmp_path / name / "metrics.jsonl"
        records = [json.loads(line) for line in metrics.read_text().splitlines()]
        for record in records:
            record["loss"] = 0.5 if record["env_step"] < 300 else late_loss
        metrics.write_text("".join(json.dumps(record) + "\n" for record in records))
    assert paired_evals.main([runs["a"], runs["b"]]) == 1
    assert "trained different agents: lane 0, env step 300, loss" in capsys.readouterr().out


@pytest.mark.parametrize(
    "flags, message",
    [
        (["--fraction", "nan"], "fraction=nan is invalid: must be in (0, 1]"),
        (["--fraction", "7"], "fraction=7.0 is invalid"),
        (["--after", "-100"], "after=-100 is invalid: must be >= 0"),
    ],
)
def test_bad_dip_rules_are_refused_before_a_result_is_written(
    flags, message, tmp_path, monkeypatch, capsys
):
    monkeypatch.setattr(common, "RESULTS_DIR", str(tmp_path / "results"))
    a = write_run(tmp_path / "a", EVALS_A)
    with pytest.raises(SystemExit) as exit_info:
        paired_evals.main([a, a, *flags, "--name", "t"])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("error: ") and message in err, err
    assert not (tmp_path / "results").exists()


def test_compared_runs_pool_their_seeds_and_differ_from_the_first_by_welch(
    tmp_path, monkeypatch, capsys
):
    """Two runs of one setting pool their lanes; a finished run's finals come from its
    eval.json, an unfinished one's from each lane's last periodic evaluation."""
    from benchmarks import compare_runs

    monkeypatch.setattr(common, "RESULTS_DIR", str(tmp_path / "results"))
    first = write_run(tmp_path / "a1", {100: [2.0, 4.0], 200: [10.0, 12.0]})
    (tmp_path / "a1" / "config.json").write_text("{}")
    lanes = [{"seed": 0, "return_mean": 11.0}, {"seed": 1, "return_mean": 13.0}]
    eval_json = {"env_steps": 200, "episodes": 10, "return_mean": 12.0, "lanes": lanes}
    (tmp_path / "a1" / "eval.json").write_text(json.dumps(eval_json))
    second = write_run(tmp_path / "a2", {100: [6.0, 8.0], 200: [14.0, 16.0]})
    (tmp_path / "a2" / "config.json").write_text("{}")
    other = write_run(tmp_path / "b", {100: [1.0, 3.0], 200: [5.0, 7.0], 300: [9.0, 11.0]})
    (tmp_path / "b" / "config.json").write_text("{}")
    argv = [f"{first},{second}", other, "--labels", "A", "B", "--name", "c"]
    assert compare_runs.main(argv) == 0
    out = capsys.readouterr().out
    assert "      100     5.0     2.0\n      200    13.0     6.0\n" in out
    assert "300" not in out.split("final evaluation")[0]  # A has no evaluation there
    result = json.loads((tmp_path / "results" / "c.json").read_text())
    a, b = result["groups"]
    assert a["finals"] == [11.0, 13.0, 14.0, 16.0] and a["final_steps"] == [200]
    assert b["finals"] == [9.0, 11.0] and b["final_steps"] == [300]
    assert a["final_mean"] == pytest.approx(13.5)
    # Welch: 10 - 13.5, the sample variances 2 (n 2) and 13/3 (n 4)
    va, vb = 2.0 / 2, (13.0 / 3) / 4
    dof = (va + vb) ** 2 / (va**2 / 1 + vb**2 / 3)
    half = stats.t.ppf(0.975, dof) * (va + vb) ** 0.5
    assert b["difference_from_first"] == pytest.approx([-3.5, -3.5 - half, -3.5 + half])
    assert a["difference_from_first"][0] == 0.0
    assert (tmp_path / "results" / "c.png").exists()
    bad = compare_runs.main([first, other, "--labels", "only-one"])
    assert bad == 2 and "give one per group (2)" in capsys.readouterr().err


def test_a_one_seed_run_is_compared_without_an_interval_and_writes_strict_json(
    tmp_path, monkeypatch, capsys
):
    from benchmarks import compare_runs

    monkeypatch.setattr(common, "RESULTS_DIR", str(tmp_path / "results"))
    runs = [write_run(tmp_path / n, {1000: [v]}) for n, v in (("one", -16.0), ("two", -12.0))]
    for name in ("one", "two"):
        (tmp_path / name / "config.json").write_text("{}")
    assert compare_runs.main([*runs, "--labels", "A", "B", "--name", "c"]) == 0
    out = capsys.readouterr().out
    assert "B (at 1k): -12.0 -> -12.0 (no interval from 1 seed); +4.0 (no interval" in out
    text = (tmp_path / "results" / "c.json").read_text()
    result = json.loads(text, parse_constant=lambda name: pytest.fail(f"{name} in the JSON"))
    assert result["groups"][1]["final_interval"] == [None, None]
    assert result["groups"][1]["difference_from_first"] == [4.0, None, None]
