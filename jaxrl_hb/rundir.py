"""The run directory: where config, metrics, checkpoints, plots and eval results live."""

import json
import os
import shutil

from jaxrl_hb.config import ConfigError, RunConfig, from_json_dict, to_json_dict

CONFIG_FILE = "config.json"
METRICS_FILE = "metrics.jsonl"
EVAL_FILE = "eval.json"
CHECKPOINT_DIR = "checkpoints"
PLOTS_DIR = "plots"
TENSORBOARD_DIR = "tensorboard"
VIDEOS_DIR = "videos"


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


def load_config(path: str, flag: str = "resume") -> RunConfig:
    """The config of an existing run directory, or a one-line ConfigError saying why not.

    flag: the argument that named the directory, for the message.
    """
    config_path = os.path.join(path, CONFIG_FILE)
    if not os.path.isdir(path):
        raise ConfigError(f"{flag}={path!r} is not a directory")
    if not os.path.isfile(config_path):
        raise ConfigError(f"{flag}={path!r} is not a run directory (no {CONFIG_FILE})")
    try:
        with open(config_path) as f:
            return from_json_dict(json.load(f))
    except (json.JSONDecodeError, TypeError) as err:
        raise ConfigError(f"{flag}={path!r}: {CONFIG_FILE} is corrupt ({err})") from None


def save_config(path: str, config: RunConfig) -> None:
    write_json(os.path.join(path, CONFIG_FILE), to_json_dict(config))


def truncate_metrics(path: str, last_env_step: int) -> list[dict]:
    """Keep the metrics records up to a checkpoint's step (atomically); return them.

    Records written after the checkpoint belong to chunks that the resumed run redoes; a
    line cut by a kill -9 ends what is kept, since everything after it is redone too.
    """
    from jaxrl_hb.metrics import read_metrics, records_until

    metrics_path = os.path.join(path, METRICS_FILE)
    kept = []
    if os.path.exists(metrics_path):
        kept = records_until(read_metrics(metrics_path), last_env_step)
    tmp = metrics_path + ".tmp"
    with open(tmp, "w") as f:
        f.writelines(json.dumps(r) + "\n" for r in kept)
    os.replace(tmp, metrics_path)
    return kept
