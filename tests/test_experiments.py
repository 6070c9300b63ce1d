"""experiments/: every experiment's budgets are valid runs; each runs end to end at smoke
(on the probe env of its algorithm: the runner's work is the same on any env)."""

import csv
import glob
import gzip
import json
import os
import shutil

import pytest

from experiments.runner import experiment
from experiments.runner.experiment import (
    BUDGETS,
    RECORD_FILES,
    SECOND_READING,
    beside_paper,
    budget_table,
    experiment_verdict,
    finished,
    load_spec,
    main,
    refresh_readme_table,
    resumable,
    run_argv,
    trained_sweep,
)
from jaxrl_hb.launch.cli import parse_args
from jaxrl_hb.launch.config import lanes, to_json_dict, validate, validate_sweep

from helpers import kept_seeds

# Runs the CLI end to end (subprocesses or whole runs): `-m "not slow"` skips it.
pytestmark = pytest.mark.slow

ROOT = os.path.join(os.path.dirname(__file__), "..", "experiments")
FOLDERS = sorted(os.path.dirname(p) for p in glob.glob(os.path.join(ROOT, "*", "experiment.json")))


def test_the_paper_experiments_are_all_there():
    names = [os.path.basename(f) for f in FOLDERS]
    assert names == [
        "ddpg_gamma",
        "ddpg_memory",
        "dqn_baseline",
        "dqn_exploration",
        "dqn_gamma",
        "dqn_memory",
    ]
    for folder in FOLDERS:
        assert os.path.isfile(os.path.join(folder, "run.py"))
        assert os.path.isfile(os.path.join(folder, "README.md"))


@pytest.mark.parametrize("folder", FOLDERS, ids=os.path.basename)
def test_readme_budget_table_matches_experiment_json(folder):
    readme = open(os.path.join(folder, "README.md")).read()
    assert budget_table(load_spec(folder)) in readme, (
        "stale table: python experiments/run_all.py --refresh-tables"
    )


@pytest.mark.parametrize("budget", BUDGETS)
@pytest.mark.parametrize("folder", FOLDERS, ids=os.path.basename)
def test_every_budget_is_a_valid_sweep(folder, budget, tmp_path):
    spec = load_spec(folder)
    config, resume, _ = parse_args(run_argv(spec, budget, str(tmp_path / "run")))
    assert resume is None
    grid = validate_sweep(validate(config))
    plan = spec["budgets"][budget]
    values = plan.get("sweep", spec["sweep"])
    # a baseline taken from another experiment's run (baseline_from) is not trained
    trained = {name: v[1:] for name, v in values.items()} if plan.get("baseline_from") else values
    assert trained == trained_sweep(spec, budget)
    expected = plan["seeds"] * max(1, len(next(iter(trained.values()), [None])))
    assert len(grid) == len(lanes(config)) == expected
    for name, swept in trained.items():
        assert sorted({getattr(lane, name) for lane in grid}) == sorted(swept)


def _smoke_params():
    """The folders, the two DDPG ones on one xdist worker in turn: their smoke sweeps
    have the same shapes (4 lanes, memory 1000), so the second loads the first's
    compiled programs from the suite's compilation cache (measured: 25 s, not 104 s)."""
    for folder in FOLDERS:
        ddpg = load_spec(folder)["algo"] == "ddpg"
        marks = [pytest.mark.xdist_group("ddpg_smoke")] if ddpg else []
        yield pytest.param(folder, marks=marks, id=os.path.basename(folder))


# The probe env each algorithm's smoke runs train on here.
PROBE_ENV = {"ddpg": "probe", "dqn": "pixel-probe"}


@pytest.mark.parametrize("folder", list(_smoke_params()))
def test_smoke_budget_writes_figures_and_summary(folder, tmp_path, capsys, monkeypatch):
    spec, figures, run = load_spec(folder), tmp_path / "figures", tmp_path / "run"
    real_argv = experiment.run_argv
    monkeypatch.setattr(
        experiment,
        "run_argv",
        lambda spec, budget, out, *seeds: (
            real_argv(spec, budget, out, *seeds) + ["--env", PROBE_ENV[spec["algo"]]]
        ),
    )
    code = main(folder, ["--out", str(run), "--figures-dir", str(figures)])
    assert code == 0
    figure_names = ["smoke_curves.png", "smoke_return.png", "smoke_run", "smoke_summary.csv"]
    if spec["sweep"]:  # the verdict on the paper's claim (none for the unswept baseline)
        figure_names.append("smoke_verdict.md")
    assert sorted(os.listdir(figures)) == figure_names
    # The run's record (no checkpoints) is kept with the figures, equal to the run's files
    # (the metrics gzipped).
    record = figures / "smoke_run"
    kept = [n + (".gz" if n == "metrics.jsonl" else "") for n in RECORD_FILES]
    assert sorted(os.listdir(record)) == sorted(kept)
    for name, stored in zip(RECORD_FILES, kept, strict=True):
        data = (record / stored).read_bytes()
        data = gzip.decompress(data) if stored.endswith(".gz") else data
        assert data == (run / name).read_bytes()
    # ...and redraws beside the paper from the record alone.
    drawn = beside_paper(folder, "smoke", str(record), str(tmp_path / "paper.png"))
    assert open(drawn, "rb").read(8) == b"\x89PNG\r\n\x1a\n"
    if spec["sweep"]:  # ...and judges the claim again from it, one row per other value
        verdict = (figures / "smoke_verdict.md").read_text()
        assert verdict == experiment_verdict(folder, "smoke", str(record)) + "\n"
        values = next(iter(spec["budgets"]["smoke"].get("sweep", spec["sweep"]).values()))
        pre_set = verdict.split(SECOND_READING)[0]  # the budget's own reading's table
        assert pre_set.count("| **") == len(values) - 1
    for png in ("smoke_curves.png", "smoke_return.png"):
        assert (figures / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # One summary row per swept value, each the mean of its seeds' final greedy returns.
    plan = spec["budgets"]["smoke"]
    swept = plan.get("sweep", spec["sweep"])
    rows = list(csv.DictReader(open(figures / "smoke_summary.csv")))
    eval_lanes = json.loads((run / "eval.json").read_text())["lanes"]
    assert len(eval_lanes) == plan["seeds"] * len(rows)
    assert len(rows) == max(1, len(next(iter(swept.values()), [])))
    for row in rows:
        members = [
            lane["return_mean"]
            for lane in eval_lanes
            if all(str(lane[name]) == row[name] for name in swept)
        ]
        assert int(row["n_seeds"]) == len(members) == plan["seeds"]
        assert float(row["final_return_mean"]) == pytest.approx(sum(members) / len(members))
    config = json.loads((run / "config.json").read_text())
    assert config["preset"] == spec["preset"]
    assert config["env"] == PROBE_ENV[spec["algo"]]
    assert config["total_steps"] == plan["flags"]["total_steps"]
    if os.path.basename(folder) == "ddpg_memory":  # the cheapest: rerunning resumes it
        before = (run / "metrics.jsonl").read_text()
        capsys.readouterr()
        evaluated = (run / "eval.json").stat().st_mtime_ns
        shutil.rmtree(figures)
        assert main(folder, ["--out", str(run), "--figures-dir", str(figures)]) == 0
        out = capsys.readouterr().out
        assert f"python -m jaxrl_hb.run --resume {run}" in out and "has finished" in out
        assert (run / "metrics.jsonl").read_text() == before  # finished: nothing retrained
        assert (run / "eval.json").stat().st_mtime_ns == evaluated  # nor evaluated again
        assert sorted(os.listdir(figures)) == figure_names  # figures copied again
        _add_a_seed(folder, figures, tmp_path / "seed2", capsys)


def _add_a_seed(folder, figures, out, capsys):
    """--seeds 3 on ddpg_memory's finished 2-seed smoke budget trains seed 2 alone and
    merges it into the kept record; asked again, or rerun without it, nothing trains."""
    record = figures / "smoke_run"
    with open(record / "eval.json") as f:
        before = json.load(f)["lanes"]
    capsys.readouterr()
    assert main(folder, ["--out", str(out), "--figures-dir", str(figures), "--seeds", "3"]) == 0
    assert "--seeds 1 --seed 2" in capsys.readouterr().out
    config = json.loads((record / "config.json").read_text())
    assert (config["seed"], config["seeds"]) == (0, 3)
    with open(record / "eval.json") as f:
        after = json.load(f)["lanes"]
    assert [(e["memory_size"], e["seed"]) for e in after] == [
        (m, s) for m in (1000, 100) for s in range(3)
    ]
    assert [e for e in after if e["seed"] < 2] == before  # the kept seeds as measured
    rows = list(csv.DictReader(open(figures / "smoke_summary.csv")))
    assert [int(row["n_seeds"]) for row in rows] == [3, 3]
    for argv in (["--seeds", "3"], []):  # the kept 3 seeds are neither retrained nor replaced
        assert main(folder, ["--out", str(out), "--figures-dir", str(figures), *argv]) == 0
        assert "3 seeds per value: nothing to train" in capsys.readouterr().out
        assert json.loads((record / "eval.json").read_text())["lanes"] == after


def test_a_changed_experiment_is_not_resumed(tmp_path):
    # A run directory of other settings is refused (naming --force), never continued.
    folder = os.path.join(ROOT, "ddpg_gamma")
    spec = load_spec(folder)
    run = tmp_path / "run"
    argv = run_argv(spec, "smoke", str(run))
    config, _, _ = parse_args(argv)
    from jaxrl_hb.store import rundir

    rundir.create(str(run), to_json_dict(config))
    (run / rundir.CHECKPOINT_DIR / "100").mkdir(parents=True)  # looks checkpointed
    assert resumable(str(run), argv)
    other = run_argv(spec, "smoke", str(run)) + ["--tau", "0.5"]
    assert not resumable(str(run), other)
    assert not resumable(str(tmp_path / "missing"), argv)
    # Moved (or linked) elsewhere, the same run still counts: `out` is where, not what.
    moved = tmp_path / "moved"
    shutil.move(str(run), str(moved))
    assert resumable(str(moved), run_argv(spec, "smoke", str(moved)))


def test_only_a_run_evaluated_at_its_total_steps_counts_as_finished(tmp_path):
    from jaxrl_hb.store import rundir

    spec = load_spec(os.path.join(ROOT, "ddpg_gamma"))
    config, _, _ = parse_args(run_argv(spec, "smoke", str(tmp_path / "run")))
    run = tmp_path / "run"
    rundir.create(str(run), to_json_dict(config))
    assert not finished(str(run))  # no eval.json yet
    (run / "summary.csv").write_text("gamma\n")
    for steps, done in [(config.total_steps - 1, False), (config.total_steps, True)]:
        (run / "eval.json").write_text(json.dumps({"env_steps": steps}))
        assert finished(str(run)) == done


def test_paper_marks_follow_the_sweep_position_at_every_budget():
    """The paper's levels go to the groups at the same sweep position, whatever the values
    at that budget (memory sizes are rescaled); groups of other values get none."""
    from experiments.runner.experiment import paper_marks
    from jaxrl_hb.analysis.aggregate import Group

    spec = load_spec(os.path.join(ROOT, "dqn_gamma"))
    groups = [Group({"gamma": g}, (i,), (0,)) for i, g in enumerate([0.8, 0.99, 0.5])]
    assert paper_marks(spec, "long", groups) == [(1, 2.0, "paper: 2 at gamma=0.99")]
    baseline = load_spec(os.path.join(ROOT, "dqn_baseline"))
    assert paper_marks(baseline, "long", [Group({}, (0, 1), (0, 1))]) == [(0, 2.0, "paper: 2")]
    memory = load_spec(os.path.join(ROOT, "dqn_memory"))
    assert paper_marks(memory, "long", [Group({"memory_size": 100000}, (0,), (0,))]) == []


def test_unknown_budget_is_refused(capsys):
    with pytest.raises(SystemExit):
        main(FOLDERS[0], ["--budget", "huge"])
    assert "invalid choice: 'huge'" in capsys.readouterr().err


def load_run_all():
    import importlib.util

    spec = importlib.util.spec_from_file_location("run_all", os.path.join(ROOT, "run_all.py"))
    run_all = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(run_all)
    return run_all


def test_run_all_knows_every_experiment_and_refuses_others(capsys):
    run_all = load_run_all()
    assert sorted(run_all.ORDER) == sorted(os.path.basename(f) for f in FOLDERS)
    with pytest.raises(SystemExit) as exit_info:
        run_all.main(["--budget", "smoke", "dqn_gama"])
    assert exit_info.value.code == 2
    assert "unknown experiment 'dqn_gama'" in capsys.readouterr().err
    assert run_all.main(["--refresh-tables"]) == 0  # the committed tables are current
    assert capsys.readouterr().out == ""


def test_run_all_skips_an_experiment_whose_finished_record_is_kept(tmp_path, monkeypatch, capsys):
    """dqn_exploration's long record (eval.json included) is committed; on a machine
    without its run directory the chain must not train it again, unless --rerun."""
    run_all = load_run_all()
    trained = []
    monkeypatch.setattr(
        run_all, "run_experiment", lambda folder, *a, **k: trained.append(folder) or 0
    )
    monkeypatch.chdir(tmp_path)  # no runs/ here
    assert run_all.main(["--budget", "long", "dqn_exploration"]) == 0
    assert trained == []
    assert "dqn_exploration (long): finished, its record is kept" in capsys.readouterr().out
    assert run_all.main(["--budget", "long", "--rerun", "dqn_exploration"]) == 0
    assert [os.path.basename(f) for f in trained] == ["dqn_exploration"]
    # a run directory on this machine is resumed (or its figures copied), never skipped
    os.makedirs(tmp_path / "runs" / "experiments" / "dqn_exploration-long")
    assert run_all.main(["--budget", "long", "dqn_exploration"]) == 0
    assert len(trained) == 2


def test_refresh_rewrites_a_table_of_an_older_header(tmp_path):
    """A README whose budget table predates a column (here the verdict reading) is found
    by the header's start and rewritten whole, the text around it kept."""
    folder = tmp_path / "ddpg_memory"
    shutil.copytree(
        os.path.join(ROOT, "ddpg_memory"), folder, ignore=shutil.ignore_patterns("figures")
    )
    current = budget_table(load_spec(str(folder)))
    old = "| budget | baseline preset | seeds | sweep | flags |\n|---|---|---|---|---|\n| `a` | x |"
    (folder / "README.md").write_text(f"# title\n\n{old}\n\nafter\n")
    assert refresh_readme_table(str(folder)) is True
    assert (folder / "README.md").read_text() == f"# title\n\n{current}\n\nafter\n"
    assert "| `long` | `crossq128` | 3 |" in current and current.endswith("| late |")
    assert refresh_readme_table(str(folder)) is False  # current now: nothing to write


def test_run_all_adds_seeds_to_kept_records_in_their_own_run_directories(
    tmp_path, monkeypatch, capsys
):
    """--seeds on the committed long records, whatever count they hold: as many as the
    record holds trains nothing (the runner says so); one more trains that seed alone in a
    directory of its own; an experiment that reuses the baseline's lanes is told to add
    the seed to the baseline first. None is skipped as kept."""
    from jaxrl_hb.launch import train

    run_all = load_run_all()
    held = kept_seeds()
    trained = []  # the training CLI's argv; its exit status 3 stops the chain there
    monkeypatch.setattr(train, "main", lambda argv: trained.append(argv) or 3)
    monkeypatch.chdir(tmp_path)
    assert run_all.main(["--budget", "long", "--seeds", str(held), "dqn_baseline"]) == 0
    assert trained == []  # all its seeds are in its kept record
    assert f"holds {held} seeds per value: nothing to train" in capsys.readouterr().out
    assert run_all.main(["--budget", "long", "--seeds", str(held + 1), "dqn_baseline"]) == 3
    [argv] = trained
    at = argv.index("--seeds")
    assert argv[at + 1 : at + 4] == ["1", "--seed", str(held)]
    assert argv[argv.index("--out") + 1] == os.path.join(
        "runs", "experiments", f"dqn_baseline-long-seeds{held}-{held}"
    )
    assert "skipped" not in capsys.readouterr().out
    assert run_all.main(["--budget", "long", "--seeds", str(held + 1), "dqn_memory"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "add them to it first" in err
    assert f"python experiments/dqn_baseline/run.py --budget long --seeds {held + 1}" in err
    assert len(trained) == 1  # refused before training
    with pytest.raises(SystemExit):
        run_all.main(["--budget", "long", "--seeds", "0", "dqn_memory"])
    assert "--seeds 0 is invalid" in capsys.readouterr().err
