"""Aggregation of a run's lanes (jaxrl_hb.analysis.aggregate) on synthetic run dirs: no training.

The synthetic sweep is 2 gamma values x 3 seeds of a DQN config with curves known in
closed form, written in the same record layout as run.py (lane, seed, swept values).
"""

import csv
import itertools
import json
import struct
import subprocess
import sys

import matplotlib.image
import numpy as np
import pytest

from experiments.runner.eval_table import eval_table
from experiments.runner.eval_table import main as eval_table_main
from jaxrl_hb.analysis.aggregate import (
    aggregate_run,
    align_curves,
    bootstrap_ci,
    group_curve,
    group_lanes,
    lane_final,
    main,
    read_run,
)
from jaxrl_hb.analysis.table_numbers import decimals_for, format_return
from jaxrl_hb.launch.config import RunConfig, lane_values, lanes, load_run_config, to_json_dict
from jaxrl_hb.store import metrics, rundir
from jaxrl_hb.store.metrics import lanes_of

GAMMAS = (0.9, 0.99)
SEEDS = 3
STEPS = [100 * k for k in range(1, 11)]  # 10 chunks


def loss_of(g, s, t):
    return 1.0 + g + 0.1 * s + t / 1000  # g: index of the gamma value


def episode_return_of(g, s, t):
    return 10.0 * g + s + t / 100


def eval_return_of(g, s, t):
    return 100.0 * g + 10 * s + t / 100


def logs_episode(s, k):
    # Sparse, and at different chunks per seed: seeds 0 and 2 at even chunks, seed 1 at odd.
    return (k + s) % 2 == 0


def sweep_records(config, with_eval=True):
    records = []
    for k, t in enumerate(STEPS, start=1):
        for index, lane in enumerate(lanes(config)):
            g, s = GAMMAS.index(lane.gamma), lane.seed - config.seed
            records.append(
                {
                    "env_step": t,
                    "episodes": int(logs_episode(s, k)),
                    "episode_return": episode_return_of(g, s, t) if logs_episode(s, k) else None,
                    "episode_length": 50.0 if logs_episode(s, k) else None,
                    "updates": 8,
                    "epsilon": 1.0 - t / 1000,
                    "loss": None if k == 1 else loss_of(g, s, t),  # no update in chunk 1
                    "q_mean": None if k == 1 else 0.5 * s,
                    **(
                        {"eval_return": eval_return_of(g, s, t)} if with_eval and k % 5 == 0 else {}
                    ),
                    "lane": index,
                    **lane_values(lane, config),
                    "wall_time": float(k),
                }
            )
    return records


def write_run(path, config, records):
    rundir.create(str(path), to_json_dict(config))
    (path / rundir.METRICS_FILE).write_text("".join(json.dumps(r) + "\n" for r in records))
    return path


def sweep_config(path):
    return RunConfig(
        algo="dqn", seed=0, seeds=SEEDS, sweep=(("gamma", GAMMAS),), out=str(path), eval_every=5
    )


@pytest.fixture
def sweep_dir(tmp_path):
    path = tmp_path / "sweep"
    config = sweep_config(path)
    return write_run(path, config, sweep_records(config))


def png_size(path):
    with open(path, "rb") as f:
        header = f.read(24)
    assert header[:8] == b"\x89PNG\r\n\x1a\n"
    assert header[12:16] == b"IHDR"
    return struct.unpack(">II", header[16:24])


def read_csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


# -- bootstrap_ci ---------------------------------------------------------------------


def test_bootstrap_two_seeds_hand_computed():
    # Resampled means of {0, 1}: 0 (p 1/4), 0.5 (1/2), 1 (1/4); the 2.5% and 97.5%
    # quantiles are therefore 0 and 1, and the mean is 0.5.
    mean, low, high = bootstrap_ci(np.array([[0.0], [1.0]]))
    np.testing.assert_allclose([mean[0], low[0], high[0]], [0.5, 0.0, 1.0])


def test_bootstrap_matches_exact_enumeration():
    # Reference: all 4**4 equally likely resamples of 4 seeds, the exact quantiles of
    # their means (smallest value whose CDF reaches 2.5% / 97.5%): 0.5 and 7.75.
    values = np.array([0.0, 1.0, 2.0, 10.0])
    means = np.sort([values[list(i)].mean() for i in itertools.product(range(4), repeat=4)])
    cdf = np.arange(1, means.size + 1) / means.size
    exact_low = means[np.searchsorted(cdf, 0.025)]
    exact_high = means[np.searchsorted(cdf, 0.975)]
    assert (exact_low, exact_high) == (0.5, 7.75)
    mean, low, high = bootstrap_ci(values, n_resamples=200_000, seed=1)
    assert mean == pytest.approx(3.25)
    assert low == pytest.approx(exact_low, abs=1e-9)
    assert high == pytest.approx(exact_high, abs=1e-9)


def test_bootstrap_constant_and_single_seed_have_zero_width():
    mean, low, high = bootstrap_ci(np.full((5, 7), 0.3))
    np.testing.assert_allclose(mean, 0.3)
    np.testing.assert_allclose(high - low, 0.0, atol=1e-12)
    one = np.array([[1.0, 2.0, 3.0]])
    mean, low, high = bootstrap_ci(one)
    np.testing.assert_array_equal(mean, one[0])
    np.testing.assert_array_equal(low, one[0])
    np.testing.assert_array_equal(high, one[0])


def test_bootstrap_coverage_on_a_normal_distribution():
    # 400 independent data sets of 10 seeds from N(0, 1), one per point: the percentile
    # interval should hold the true mean about 95% of the time (it runs a little short
    # with 10 seeds, about 92%), and never be far off.
    data = np.random.default_rng(123).normal(0.0, 1.0, size=(10, 400))
    _, low, high = bootstrap_ci(data)
    coverage = np.mean((low <= 0.0) & (0.0 <= high))
    assert 0.85 <= coverage <= 0.99
    # Width near 2 * 1.96 * sigma / sqrt(n) (sample std varies, so loose).
    assert np.mean(high - low) == pytest.approx(2 * 1.96 / np.sqrt(10), rel=0.2)


def test_bootstrap_is_reproducible_and_rejects_bad_input():
    data = np.random.default_rng(0).normal(size=(6, 3))
    first, second = bootstrap_ci(data), bootstrap_ci(data)
    for a, b in zip(first, second):
        np.testing.assert_array_equal(a, b)
    assert not np.array_equal(bootstrap_ci(data, seed=1)[1], first[1])
    with pytest.raises(ValueError):
        bootstrap_ci(np.array([[1.0, np.nan], [2.0, 3.0]]))
    with pytest.raises(ValueError):
        bootstrap_ci(np.empty((0, 3)))


# -- align_curves ---------------------------------------------------------------------


def test_align_forward_fills_sparse_seeds_and_drops_incomplete_points():
    series = [([1, 3], [10.0, 30.0]), ([2, 4], [20.0, 40.0])]
    grid, values = align_curves(series)
    np.testing.assert_array_equal(grid, [2, 3, 4])  # step 1: seed 1 has no value yet
    np.testing.assert_array_equal(values, [[10.0, 30.0, 30.0], [20.0, 20.0, 40.0]])
    grid, values = align_curves(series, end=3)
    np.testing.assert_array_equal(grid, [2, 3])
    np.testing.assert_array_equal(values, [[10.0, 30.0], [20.0, 20.0]])


def test_align_bins_long_curves():
    steps = np.arange(1000)
    grid, values = align_curves([(steps, steps * 2.0), (steps, steps * 4.0)], max_points=10)
    # Ten bins of 99.9 steps over [0, 999]: centres and per-bin means of a linear curve.
    np.testing.assert_allclose(grid, 49.95 + 99.9 * np.arange(10))
    edges = np.linspace(0, 999, 11)
    expected = [steps[(steps >= a) & (steps < b)].mean() for a, b in zip(edges[:-1], edges[1:])]
    expected[-1] = steps[steps >= edges[-2]].mean()  # the last bin includes its right edge
    np.testing.assert_allclose(values, [2 * np.array(expected), 4 * np.array(expected)])


# -- grouping and curves --------------------------------------------------------------


def test_lanes_group_by_swept_value(sweep_dir):
    by_lane = lanes_of(metrics.read_metrics(str(sweep_dir / rundir.METRICS_FILE)))
    groups = group_lanes(by_lane)
    assert [g.values for g in groups] == [{"gamma": 0.9}, {"gamma": 0.99}]
    assert [g.lanes for g in groups] == [(0, 1, 2), (3, 4, 5)]
    assert [g.seeds for g in groups] == [(0, 1, 2), (0, 1, 2)]
    assert groups[0].label == "gamma=0.9 (n=3 seeds)"
    # The config's sweep names give the same grouping.
    assert group_lanes(by_lane, sweep_names=["gamma"]) == groups


def test_runs_without_a_sweep_are_one_group():
    config = RunConfig(algo="dqn", seed=4, seeds=2)
    # As the launcher writes them: metrics, then lane, its seed and swept values, wall_time.
    records = [{"env_step": 10, "loss": 1.0, "lane": i, "seed": 4 + i} for i in range(2)]
    assert [(g.values, g.seeds) for g in group_lanes(lanes_of(records))] == [({}, (4, 5))]
    single = [{"env_step": 10, "loss": 1.0}, {"env_step": 20, "loss": 2.0}]
    (group,) = group_lanes(lanes_of(single), sweep_names=[], default_seed=config.seed)
    assert (group.values, group.lanes, group.seeds, group.label) == (
        {},
        (0,),
        (4,),
        "run (n=1 seed)",
    )


def test_group_curves_hold_the_seed_means(sweep_dir):
    by_lane = lanes_of(metrics.read_metrics(str(sweep_dir / rundir.METRICS_FILE)))
    groups = group_lanes(by_lane)
    for g, group in enumerate(groups):
        loss = group_curve(by_lane, group, "loss")
        np.testing.assert_array_equal(loss["steps"], STEPS[1:])  # chunk 1 logged no loss
        expected = [np.mean([loss_of(g, s, t) for s in range(SEEDS)]) for t in STEPS[1:]]
        np.testing.assert_allclose(loss["mean"], expected)
        assert np.all(loss["low"] < loss["mean"]) and np.all(loss["mean"] < loss["high"])
        # Resampled means of seeds' offsets 0, 0.1, 0.2 stay within [min, max] seed.
        assert np.all(loss["low"] >= np.array(expected) - 0.1 - 1e-9)
        assert np.all(loss["high"] <= np.array(expected) + 0.1 + 1e-9)

        epsilon = group_curve(by_lane, group, "epsilon")  # the same for every seed
        np.testing.assert_allclose(epsilon["mean"], [1 - t / 1000 for t in STEPS])
        np.testing.assert_allclose(epsilon["high"] - epsilon["low"], 0.0, atol=1e-12)

        # Sparse episode returns, forward filled: at step 200 seeds 0 and 2 have just
        # logged, seed 1 last logged at step 100; at step 300 only seed 1 logged anew.
        returns = group_curve(by_lane, group, "episode_return")
        assert returns["steps"][0] == 200
        r = episode_return_of
        at_200 = np.mean([r(g, 0, 200), r(g, 1, 100), r(g, 2, 200)])
        at_300 = np.mean([r(g, 0, 200), r(g, 1, 300), r(g, 2, 200)])
        np.testing.assert_allclose(returns["mean"][:2], [at_200, at_300])

        evals = group_curve(by_lane, group, "eval_return")
        np.testing.assert_array_equal(evals["steps"], [500, 1000])
        np.testing.assert_allclose(evals["mean"], [100 * g + 10 + t / 100 for t in (500, 1000)])


def test_a_half_logged_last_chunk_is_not_forward_filled(tmp_path):
    config = sweep_config(tmp_path / "partial")
    records = sweep_records(config)
    # Only lane 0 logged the last chunk, and its line was cut (a run still writing).
    partial = records[: -2 * SEEDS + 1]
    lines = "".join(json.dumps(r) + "\n" for r in partial) + '{"env_step": 11'
    rundir.create(str(tmp_path / "partial"), to_json_dict(config))
    (tmp_path / "partial" / rundir.METRICS_FILE).write_text(lines)
    by_lane = lanes_of(metrics.read_metrics(str(tmp_path / "partial" / rundir.METRICS_FILE)))
    (first, _) = group_lanes(by_lane)
    assert group_curve(by_lane, first, "loss")["steps"][-1] == STEPS[-2]


# -- finals and the summary -----------------------------------------------------------


def test_a_gzipped_copy_of_the_metrics_reads_and_aggregates_as_the_original(sweep_dir, tmp_path):
    """A kept record holds metrics.jsonl.gz only: it reads to the same records, and the
    directory aggregates to the same summary."""
    original = sweep_dir / rundir.METRICS_FILE
    kept = tmp_path / "kept"
    kept.mkdir()
    (kept / rundir.CONFIG_FILE).write_bytes((sweep_dir / rundir.CONFIG_FILE).read_bytes())
    packed = metrics.compress_copy(str(original), str(kept / rundir.METRICS_FILE))
    assert packed.endswith(".gz") and not (kept / rundir.METRICS_FILE).exists()
    assert metrics.stored_path(str(kept / rundir.METRICS_FILE)) == packed
    assert metrics.read_metrics(str(kept / rundir.METRICS_FILE)) == metrics.read_metrics(
        str(original)
    )
    assert aggregate_run(str(kept))["rows"] == aggregate_run(str(sweep_dir))["rows"]


def test_normalised_loss_is_the_td_loss_over_the_squared_mean_q(sweep_dir):
    """Derived on reading: loss / q_mean^2 where both are logged and q_mean is not 0."""
    records = metrics.read_metrics(str(sweep_dir / rundir.METRICS_FILE))
    for record in records:
        if record["loss"] is None or not record["q_mean"]:
            assert metrics.NORMALISED_LOSS not in record  # chunk 1, or seed 0's q_mean 0
        else:
            assert record[metrics.NORMALISED_LOSS] == pytest.approx(
                record["loss"] / record["q_mean"] ** 2
            )
    ddpg = metrics.with_normalised_loss({"critic_loss": 8.0, "actor_loss": -3.0, "q_mean": -2.0})
    assert ddpg[metrics.NORMALISED_LOSS] == 2.0  # DDPG's TD loss is its critic's
    assert metrics.NORMALISED_LOSS in metrics.PLOTTED_METRICS


def test_lane_final_prefers_eval_json_then_eval_return_then_last_episodes():
    rows = [{"env_step": t, "episode_return": float(t)} for t in range(1, 21)]
    assert lane_final(rows) == (pytest.approx(19.5), "episode_return")  # last 2 of 20
    rows[5]["eval_return"] = 7.0
    assert lane_final(rows) == (7.0, "eval_return")
    assert lane_final(rows, {"return_mean": 3.0}) == (3.0, "eval.json")
    assert lane_final([{"env_step": 1, "episode_return": None}])[1] == "none"


def test_aggregate_run_writes_plots_and_summary(sweep_dir):
    result = aggregate_run(str(sweep_dir))
    plots = sweep_dir / rundir.PLOTS_DIR
    assert result["paths"] == [
        str(sweep_dir / "summary.csv"),
        str(plots / "aggregate_return.png"),
        str(plots / "aggregate_loss.png"),
    ]
    assert result["return_key"] == "eval_return"
    assert result["groups"] == ["gamma=0.9 (n=3 seeds)", "gamma=0.99 (n=3 seeds)"]
    for name in ("aggregate_return.png", "aggregate_loss.png"):
        assert png_size(plots / name) == (600, 400)
        assert matplotlib.image.imread(plots / name).shape[:2] == (400, 600)

    rows = read_csv(sweep_dir / "summary.csv")
    assert [row["gamma"] for row in rows] == ["0.9", "0.99"]
    for g, row in enumerate(rows):
        # No eval.json: each lane's last periodic eval, at step 1000.
        finals = [eval_return_of(g, s, 1000) for s in range(SEEDS)]
        assert row["n_seeds"] == "3" and row["source"] == "eval_return"
        assert [float(row[f"final_seed{s}"]) for s in range(SEEDS)] == finals
        mean, low, high = (
            float(row["final_return_mean"]),
            float(row["ci_low"]),
            float(row["ci_high"]),
        )
        assert mean == pytest.approx(np.mean(finals))
        assert min(finals) <= low < mean < high <= max(finals)
        reference = bootstrap_ci(np.array(finals))
        assert (low, high) == (pytest.approx(reference[1]), pytest.approx(reference[2]))
    assert result["rows"][0]["final_return_mean"] == pytest.approx(
        float(rows[0]["final_return_mean"])
    )
    table = result["table"].splitlines()
    assert table[0].split() == list(rows[0])
    assert table[1].split()[:3] == ["0.9", "3", "20.00"]


def test_finals_come_from_eval_json_when_present(sweep_dir):
    # Per-lane entries as run.py writes them, in another order than the lanes: matched by
    # seed and swept values, not by position.
    config = load_run_config(str(sweep_dir))
    entries = [
        {**lane_values(lane, config), "return_mean": 1000.0 * GAMMAS.index(lane.gamma) + lane.seed}
        for lane in lanes(config)
    ]
    rundir.write_json(
        str(sweep_dir / rundir.EVAL_FILE), {"env_steps": STEPS[-1], "lanes": entries[::-1]}
    )
    result = aggregate_run(str(sweep_dir))
    rows = read_csv(sweep_dir / "summary.csv")
    for g, row in enumerate(rows):
        assert row["source"] == "eval.json"
        assert [float(row[f"final_seed{s}"]) for s in range(SEEDS)] == [
            1000.0 * g + s for s in range(SEEDS)
        ]
        assert float(row["final_return_mean"]) == pytest.approx(1000.0 * g + 1)
    assert result["notes"] == []


def test_training_returns_are_plotted_without_evals(tmp_path):
    config = sweep_config(tmp_path / "noeval")
    path = write_run(tmp_path / "noeval", config, sweep_records(config, with_eval=False))
    result = aggregate_run(str(path))
    assert result["return_key"] == "episode_return"
    rows = read_csv(path / "summary.csv")
    # 5 training episodes per lane: the last 10% is the last one (at step 1000 or 900).
    last = {0: 1000, 1: 900, 2: 1000}
    assert [float(rows[1][f"final_seed{s}"]) for s in range(SEEDS)] == [
        episode_return_of(1, s, last[s]) for s in range(SEEDS)
    ]
    assert {row["source"] for row in rows} == {"episode_return"}


# -- the CLI --------------------------------------------------------------------------


def test_cli_prints_the_table_and_paths(sweep_dir, capsys):
    assert main([str(sweep_dir)]) == 0
    out = capsys.readouterr().out
    assert "final_return_mean" in out and "gamma" in out
    assert f"wrote {sweep_dir / 'summary.csv'}" in out


def test_cli_reports_a_missing_dir_in_one_line(tmp_path, capsys):
    assert main([str(tmp_path / "nope")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1 and "not a directory" in err
    assert main([str(tmp_path)]) == 2  # a directory, but no metrics.jsonl
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "metrics.jsonl" in err and err.count("\n") == 1


def test_cli_module_exits_2_without_a_traceback(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "jaxrl_hb.aggregate", str(tmp_path / "nope")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    assert proc.stderr.startswith("error: ") and "Traceback" not in proc.stderr
    assert proc.stderr.count("\n") == 1


# -- eval_table ----------------------------------------------------------------------


def test_eval_table_means_over_seeds_per_step(sweep_dir):
    # Periodic evals at chunks 5 and 10 (t = 500, 1000): 100 g + 10 s + t / 100, so the
    # mean over seeds 0-2 is 100 g + 10 + t / 100. Without eval.json the final column is
    # each lane's last periodic eval (t = 1000). A value from 100 up makes the whole
    # table whole numbers (Hopper returns); below, one decimal (Breakout scores).
    assert (decimals_for([1.5, 99.0, float("nan")]), decimals_for([3.0, -100.0])) == (1, 0)
    assert decimals_for([None, 250.0]) == 0 and decimals_for([]) == 1
    assert [format_return(v, 1) for v in (99.96, -20.74, None, float("nan"))] == [
        "100.0",
        "-20.7",
        "-",
        "-",
    ]
    assert [format_return(v, 0) for v in (3142.7, -150.2, 12.5)] == ["3143", "-150", "12"]
    table = eval_table(str(sweep_dir)).splitlines()
    assert table[0] == "| agent steps | 500 | 1k | final (last periodic) |"
    assert table[1] == "|---|---|---|---|"
    assert table[2] == "| gamma 0.9 | 15 | 20 | **20** |"
    assert table[3] == "| gamma 0.99 | 115 | 120 | **120** |"


def test_eval_table_every_seeds_and_eval_json(sweep_dir):
    # --every keeps the evaluations at its multiples; eval.json entries give the finals;
    # a table with a value from 100 up is written in whole numbers.
    entries = [
        {"seed": s, "gamma": g, "return_mean": 1000.0 * k + s}
        for k, g in enumerate(GAMMAS)
        for s in range(SEEDS)
    ]
    rundir.write_json(
        str(sweep_dir / rundir.EVAL_FILE), {"env_steps": STEPS[-1], "episodes": 1, "lanes": entries}
    )
    table = eval_table(str(sweep_dir), every=1000, with_seeds=True).splitlines()
    assert table[0] == "| agent steps | 1k | final (`eval.json`) |"
    assert table[2] == "| gamma 0.9 | 20 (10 / 20 / 30) | **1 (0 / 1 / 2)** |"
    assert table[3] == "| gamma 0.99 | 120 (110 / 120 / 130) | **1001 (1000 / 1001 / 1002)** |"


def test_eval_table_bad_input_is_one_line(sweep_dir, tmp_path, capsys):
    assert eval_table_main([str(sweep_dir), "--every", "0"]) == 2
    assert "--every must be positive" in capsys.readouterr().err
    assert eval_table_main([str(sweep_dir), "--every", "300"]) == 2
    assert "logged no eval_return at a multiple of 300" in capsys.readouterr().err
    assert eval_table_main([str(tmp_path / "missing")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: run dir") and err.count("\n") == 1


def test_late_evals_means_each_lanes_evaluations_after_a_step(sweep_dir):
    # benchmarks/late_evals.py: evals at t = 500 and 1000 are 100 g + 10 s + t / 100;
    # after step 600 only t = 1000 counts, after step 0 both (mean at t = 750).
    from benchmarks.late_evals import late_means

    run = read_run(str(sweep_dir))
    first = run["groups"][0]  # gamma 0.9, seeds 0-2
    assert late_means(run["by_lane"], first.lanes, 600) == [10.0, 20.0, 30.0]
    assert late_means(run["by_lane"], first.lanes, 0) == [7.5, 17.5, 27.5]
    # After the last evaluation no lane has one: none is averaged (no NaN means).
    assert late_means(run["by_lane"], first.lanes, 1000) == []


def test_tail_metrics_average_each_lanes_last_steps(sweep_dir):
    # benchmarks/tail_metrics.py: the last 200 steps are t = 900 and 1000; gamma 0.9's loss
    # is 1 + 0.1 s + t / 1000 (mean 2.05 over t and seeds), q_mean 0.5 s (mean 0.5), so
    # the normalised loss (a ratio of the means) is 2.05 / 0.5^2.
    from benchmarks.tail_metrics import group_tails

    tails = dict(group_tails(read_run(str(sweep_dir)), 200))
    first = tails["gamma=0.9 (n=3 seeds)"]
    assert first["td_loss"] == pytest.approx(2.05)
    assert first["q_mean"] == pytest.approx(0.5)
    assert first["normalised_loss"] == pytest.approx(2.05 / 0.25)
    assert first["episode_length"] == pytest.approx(50.0)
    assert tails["gamma=0.99 (n=3 seeds)"]["td_loss"] == pytest.approx(3.05)
