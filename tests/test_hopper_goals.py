"""benchmarks/hopper_goals.py: the Hopper learner goals read from a run's records."""

import json

from benchmarks import hopper_goals


def records_of(curves: dict, every: int = 15_000, last: int | None = None) -> list[dict]:
    """Metrics records of lanes evaluated every `every` steps: curves[lane] lists the
    returns; wall_time is one minute per 15k env steps."""
    records = []
    for lane, values in curves.items():
        for i, value in enumerate(values):
            step = (i + 1) * every
            records.append(
                {"lane": lane, "env_step": step, "wall_time": 60.0 * step / 15_000,
                 "eval_return": value}
            )  # fmt: skip
        if last is not None:
            records.append({"lane": lane, "env_step": last, "wall_time": 60.0 * last / 15_000})
    return records


def test_the_mean_is_read_at_the_evaluation_nearest_the_step():
    curves = {0: [(90_000, 1000.0), (105_000, 3000.0)], 1: [(90_000, 2000.0), (105_000, 2000.0)]}
    assert hopper_goals.mean_near(curves, 100_000) == (105_000, 2500.0)
    # 96k sits 6k from 90k and 9k from 105k.
    assert hopper_goals.mean_near(curves, 96_000) == (90_000, 1500.0)
    # Ties go to the later evaluation.
    assert hopper_goals.mean_near(curves, 97_500) == (105_000, 2500.0)


def test_a_step_the_run_may_still_evaluate_nearer_is_not_reached():
    curves = {0: [(75_000, 1.0), (90_000, 2.0)]}
    assert hopper_goals.mean_near(curves, 100_000) is None
    assert hopper_goals.mean_near(curves, 96_000) == (90_000, 2.0)


def test_dips_are_evaluations_after_the_step_below_the_fraction_of_their_lanes_best():
    curves = {
        0: [(150_000, 1000.0), (165_000, 3000.0), (180_000, 1799.0), (195_000, 1800.0)],
        1: [(150_000, 100.0), (165_000, 1000.0)],  # 100 is before "after": not a dip
    }
    assert hopper_goals.dips(curves, after=150_000, fraction=0.6) == [
        {"lane": 0, "env_step": 180_000, "value": 1799.0, "best": 3000.0}
    ]


def test_goal_rows_judge_a_300k_run_and_leave_the_1m_goals_unreached():
    # 20 evaluations per lane to 300k; lane 1 falls to 1000 (best 3600) at 225k.
    lane0 = [2900.0] * 6 + [3600.0] * 14
    lane1 = [2700.0] * 6 + [3600.0] * 8 + [1000.0] + [3600.0] * 5
    rows = hopper_goals.goal_rows(records_of({0: lane0, 1: lane1}), final=None)
    by_goal = {row["goal"]: row for row in rows}
    assert by_goal["mean at 100k >= 2800"] == {
        "goal": "mean at 100k >= 2800", "measured": "3600 (at 105k)", "met": True
    }  # fmt: skip
    assert by_goal["mean at 300k >= 3500"]["met"] is True
    dip = by_goal["no evaluation after 150k below 60% of its seed's best"]
    assert dip["met"] is False
    assert dip["measured"] == "1 below: lane 1 1000 at 225k (best 3600)"
    assert by_goal["300k in <= 60 min (run clock)"] == {
        "goal": "300k in <= 60 min (run clock)", "measured": "20.0 min", "met": True
    }  # fmt: skip
    unreached = [row for row in rows if row["met"] is None]
    assert [row["goal"] for row in unreached] == [
        "mean of the evaluations over the last 400k at 1M >= 3500",
        "final evaluation at 1M >= 4000",
    ]
    assert hopper_goals.describe(unreached[0]).endswith(": not reached")


def test_the_1m_goals_read_the_last_400k_and_the_final_evaluation():
    # Evaluations every 100k to 900k, the run ends at 1,002,000 (the chunk past 1M).
    lane0 = [1000.0] * 6 + [3000.0, 4000.0, 5000.0]  # 700k, 800k, 900k are after 602k
    records = records_of({0: lane0}, every=100_000, last=1_002_000)
    final = {"env_step": 1_002_000, "episodes": 10, "mean": 4100.0, "per_seed": {0: 4100.0}}
    rows = {row["goal"]: row for row in hopper_goals.goal_rows(records, final)}
    late = rows["mean of the evaluations over the last 400k at 1M >= 3500"]
    assert (late["measured"], late["met"]) == ("4000", True)
    assert rows["final evaluation at 1M >= 4000"]["met"] is True


def test_the_cli_judges_a_run_directory_and_refuses_one_without_evaluations(
    tmp_path, monkeypatch, capsys
):
    run = tmp_path / "run"
    run.mkdir()
    monkeypatch.setattr(hopper_goals, "write_result", lambda name, data: str(tmp_path / name))
    (run / "metrics.jsonl").write_text(json.dumps({"lane": 0, "env_step": 3000}) + "\n")
    monkeypatch.setattr("sys.argv", ["hopper_goals.py", str(run)])
    assert hopper_goals.main() == 2
    assert "has no periodic evaluation yet" in capsys.readouterr().err
    lines = [json.dumps(r) for r in records_of({0: [3000.0] * 7})]
    (run / "metrics.jsonl").write_text("\n".join(lines) + "\n")
    assert hopper_goals.main() == 0
    out = capsys.readouterr().out
    assert "mean at 100k >= 2800: met: 3000 (at 105k)" in out
    assert "mean at 300k >= 3500: not reached" in out


def test_a_directory_without_metrics_is_one_line_and_exit_2(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr("sys.argv", ["hopper_goals.py", str(tmp_path / "nothing-here")])
    assert hopper_goals.main() == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "has no metrics.jsonl" in err
