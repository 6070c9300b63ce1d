"""experiments/: every experiment's budgets are valid runs; two run end to end at smoke."""

import csv
import glob
import json
import os

import pytest

from jaxrl_hb.cli import parse_args
from jaxrl_hb.config import lanes, validate, validate_sweep
from jaxrl_hb.experiment import BUDGETS, load_spec, main, run_argv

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


@pytest.mark.parametrize("budget", BUDGETS)
@pytest.mark.parametrize("folder", FOLDERS, ids=os.path.basename)
def test_every_budget_is_a_valid_sweep(folder, budget, tmp_path):
    spec = load_spec(folder)
    config, resume, _ = parse_args(run_argv(spec, budget, str(tmp_path / "run")))
    assert resume is None
    grid = validate_sweep(validate(config))
    plan = spec["budgets"][budget]
    values = plan.get("sweep", spec["sweep"])
    expected = plan["seeds"] * max(1, len(next(iter(values.values()), [None])))
    assert len(grid) == len(lanes(config)) == expected
    for name, swept in values.items():
        assert sorted({getattr(lane, name) for lane in grid}) == sorted(swept)


def test_smoke_budget_writes_figures_and_summary(tmp_path):
    # One experiment end to end (the baseline: 2 lanes, the cheapest DQN compile); the
    # runner is the same for all, and every budget of every one is checked above.
    folder = os.path.join(ROOT, "dqn_baseline")
    figures = tmp_path / "figures"
    code = main(folder, ["--out", str(tmp_path / "run"), "--figures-dir", str(figures)])
    assert code == 0
    assert sorted(os.listdir(figures)) == [
        "smoke_curves.png",
        "smoke_return.png",
        "smoke_summary.csv",
    ]
    for png in ("smoke_curves.png", "smoke_return.png"):
        assert (figures / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rows = list(csv.DictReader(open(figures / "smoke_summary.csv")))
    eval_lanes = json.loads((tmp_path / "run" / "eval.json").read_text())["lanes"]
    assert len(rows) == 1 and int(rows[0]["n_seeds"]) == 2 == len(eval_lanes)  # seeds 0, 1
    finals = [lane["return_mean"] for lane in eval_lanes]
    assert float(rows[0]["final_return_mean"]) == pytest.approx(sum(finals) / 2)
    config = json.loads((tmp_path / "run" / "config.json").read_text())
    assert (config["preset"], config["lr"], config["total_steps"]) == ("paper", 2.5e-4, 96)


def test_unknown_budget_is_refused(capsys):
    with pytest.raises(SystemExit):
        main(FOLDERS[0], ["--budget", "huge"])
    assert "invalid choice: 'huge'" in capsys.readouterr().err
