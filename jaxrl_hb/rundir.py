"""The run directory: where config, metrics, checkpoints, plots and eval results live."""

import json
import os
import shutil

from jaxrl_hb.config import ConfigError, RunConfig, to_json_dict

CONFIG_FILE = "config.json"
METRICS_FILE = "metrics.jsonl"
EVAL_FILE = "eval.json"
CHECKPOINT_DIR = "checkpoints"
PLOTS_DIR = "plots"


def default_out(config: RunConfig) -> str:
    return os.path.join("runs", f"{config.algo}-{config.env}-{config.preset}-seed{config.seed}")


def is_run_dir(path: str) -> bool:
    return os.path.isfile(os.path.join(path, CONFIG_FILE))


def check_out(path: str, force: bool) -> None:
    """Refuse to clobber anything but an explicitly forced run directory (no side effects)."""
    if not os.path.exists(path):
        return
    if not os.path.isdir(path):
        raise ConfigError(f"out={path!r} is a file: must be a directory or a new path")
    if not os.listdir(path):
        return
    if not is_run_dir(path):
        raise ConfigError(
            f"out={path!r} exists and is not a run directory (no {CONFIG_FILE}): choose a new path"
        )
    if not force:
        raise ConfigError(
            f"out={path!r} already holds a run: pass --force to overwrite it or choose a new --out"
        )


def create(path: str, config: RunConfig) -> None:
    """Make a fresh run directory (clearing a forced old run) and write config.json."""
    if is_run_dir(path):
        shutil.rmtree(path)
    os.makedirs(path, exist_ok=True)
    with open(os.path.join(path, CONFIG_FILE), "w") as f:
        json.dump(to_json_dict(config), f, indent=2)


def write_json(path: str, data: dict) -> None:
    tmp = path + ".tmp"
    with open(tmp, "w") as f:
        json.dump(data, f, indent=2)
    os.replace(tmp, path)  # atomic: a reader never sees half a file
