"""The package's layers, read from the source: which folder may import which, the package
root's size, and analysis without jax."""

import ast
import json
import pathlib
import subprocess
import sys

PACKAGE = pathlib.Path(__file__).resolve().parent.parent / "jaxrl_hb"
# What each layer may import (itself included), lowest first. `store` sits below `algos`
# because an algorithm's recorder hands its frames to `store.video`; `analysis` reads run
# directories (`store`) and never the training stack, so it runs without jax.
ALLOWED = {
    "core": {"core"},
    "envs": {"core", "envs"},
    "replay": {"core", "envs", "replay"},
    "engine": {"core", "envs", "replay", "engine"},
    "store": {"core", "store"},
    "algos": {"core", "envs", "replay", "engine", "store", "algos"},
    "analysis": {"core", "store", "analysis"},
    "launch": {"core", "envs", "replay", "engine", "store", "algos", "analysis", "launch"},
}
ENTRY_POINTS = {"__init__", "run", "evaluate", "aggregate", "export"}


def package_imports(path: pathlib.Path) -> set[str]:
    """Every `jaxrl_hb.<x>...` module a source file imports, at any depth of the file."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if node.module == "jaxrl_hb":
                names.update(f"jaxrl_hb.{alias.name}" for alias in node.names)
            elif node.module.startswith("jaxrl_hb."):
                names.add(node.module)
        elif isinstance(node, ast.Import):
            names.update(a.name for a in node.names if a.name.startswith("jaxrl_hb."))
    return names


def test_every_import_goes_down_the_layers():
    wrong = []
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(PACKAGE).parts
        if len(parts) == 1:
            assert path.stem in ENTRY_POINTS, f"{path.name} at the package root"
            continue
        layer = parts[0]
        assert layer in ALLOWED, f"{layer}/ is not a known layer"
        for name in package_imports(path):
            target = name.split(".")[1]
            if target not in ALLOWED[layer]:
                wrong.append(f"{'/'.join(parts)} imports {name}")
    assert wrong == []


def test_the_package_root_holds_only_entry_points():
    modules = {p.stem for p in PACKAGE.glob("*.py")}
    assert modules <= ENTRY_POINTS and len(modules) <= 6
    folders = {p.name for p in PACKAGE.iterdir() if p.is_dir() and p.name != "__pycache__"}
    assert folders == set(ALLOWED)


def test_no_module_shadows_the_standard_library():
    names = {p.stem for p in PACKAGE.rglob("*.py")} | {p.name for p in PACKAGE.rglob("*/")}
    assert names & set(sys.stdlib_module_names) == set()


# Blocks jax, jaxlib and mujoco at import, then summarises a run directory written by hand.
NO_JAX = r"""
import importlib.abc, json, os, sys
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in ("jax", "jaxlib", "mujoco", "flax", "optax", "orbax"):
            raise ImportError(f"{name} is blocked")
sys.meta_path.insert(0, Block())
run = sys.argv[1]
os.makedirs(run)
with open(os.path.join(run, "config.json"), "w") as f:
    json.dump({"algo": "ddpg", "env": "hopper", "seed": 0, "sweep": [["gamma", [0.99, 0.9]]]}, f)
with open(os.path.join(run, "metrics.jsonl"), "w") as f:
    for step in (100, 200):
        for lane, (seed, gamma) in enumerate([(0, 0.99), (1, 0.99), (0, 0.9), (1, 0.9)]):
            ret = step * (2 if gamma == 0.99 else 1) + seed
            f.write(json.dumps({"env_step": step, "episode_return": ret, "lane": lane,
                                "seed": seed, "gamma": gamma, "wall_time": 1.0}) + "\n")
from jaxrl_hb.analysis.aggregate import aggregate_run
result = aggregate_run(run)
import jaxrl_hb.aggregate  # the `python -m jaxrl_hb.aggregate RUN_DIR` entry point
assert jaxrl_hb.aggregate.main([run]) == 0
print(json.dumps(result["rows"]))
assert not any(m.split(".")[0] in ("jax", "mujoco") for m in sys.modules)
"""


def test_analysis_summarises_a_run_with_jax_blocked(tmp_path):
    out = subprocess.run(
        [sys.executable, "-c", NO_JAX, str(tmp_path / "run")],
        capture_output=True,
        text=True,
        env={"PATH": "/usr/bin:/bin", "MPLBACKEND": "Agg", "PYTHONPATH": str(PACKAGE.parent)},
    )
    assert out.returncode == 0, out.stderr[-2000:]
    rows = json.loads(out.stdout.strip().splitlines()[-1])
    # Final returns per gamma over its two seeds: 2 * 200 + seed and 200 + seed.
    assert [(r["gamma"], r["n_seeds"], r["final_return_mean"]) for r in rows] == [
        (0.99, 2, 400.5),
        (0.9, 2, 200.5),
    ]
    assert (tmp_path / "run" / "plots" / "aggregate_return.png").stat().st_size > 0


def test_the_experiment_runner_uses_only_the_librarys_outer_layers():
    """experiments/ drives runs through the launcher and reads them through store and
    analysis: never an algorithm, env, replay or the loop directly."""
    wrong = []
    for path in sorted((PACKAGE.parent / "experiments").rglob("*.py")):
        for name in package_imports(path):
            if name.split(".")[1] not in {"launch", "store", "analysis", "core"}:
                wrong.append(f"{path.relative_to(PACKAGE.parent)} imports {name}")
    assert wrong == []
