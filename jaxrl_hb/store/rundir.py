"""The run directory: where config, metrics, checkpoints, plots and eval results live."""

import json
import os
import shutil
import tempfile

from jaxrl_hb.core.errors import ConfigError
from jaxrl_hb.store.lock import LOCK_FILE

CONFIG_FILE = "config.json"
METRICS_FILE = "metrics.jsonl"
EVAL_FILE = "eval.json"
CHECKPOINT_DIR = "checkpoints"
PLOTS_DIR = "plots"
TENSORBOARD_DIR = "tensorboard"
VIDEOS_DIR = "videos"


def default_out(config) -> str:
    """runs/<algo>-<env>-<preset>-seed<seed> of a run config."""
    return os.path.join("runs", f"{config.algo}-{config.env}-{config.preset}-seed{config.seed}")


def is_run_dir(path: str) -> bool:
    return os.path.isfile(os.path.join(path, CONFIG_FILE))


def check_out(path: str, force: bool) -> None:
    """Refuse to clobber anything but an explicitly forced run directory (no side effects)."""
    if not os.path.exists(path):
        return
    if not os.path.isdir(path):
        raise ConfigError(f"out={path!r} is a file: must be a directory or a new path")
    if not set(os.listdir(path)) - {LOCK_FILE}:  # empty, or a lock left by a killed start
        return
    if not is_run_dir(path):
        raise ConfigError(
            f"out={path!r} exists and is not a run directory (no {CONFIG_FILE}): choose a new path"
        )
    if not force:
        raise ConfigError(
            f"out={path!r} already holds a run: pass --force to overwrite it or choose a new --out"
        )


def create(path: str, config: dict) -> None:
    """Make a fresh run directory (clearing a forced old run, but not the lock this run
    holds on it) and write config.json."""
    if is_run_dir(path):
        for name in os.listdir(path):
            if name != LOCK_FILE:
                target = os.path.join(path, name)
                shutil.rmtree(target) if os.path.isdir(target) else os.remove(target)
    os.makedirs(path, exist_ok=True)
    with open(os.path.join(path, CONFIG_FILE), "w") as f:
        json.dump(config, f, indent=2)


def write_json(path: str, data: dict) -> None:
    tmp = path + ".tmp"
    with open(tmp, "w") as f:
        json.dump(data, f, indent=2)
    os.replace(tmp, path)  # atomic: a reader never sees half a file


def read_config(path: str, flag: str = "resume") -> dict:
    """The config.json record of an existing run directory, or a one-line ConfigError
    saying why not (`launch.config.load_run_config` makes it a config).

    flag: the argument that named the directory, for the message.
    """
    config_path = os.path.join(path, CONFIG_FILE)
    if not os.path.isdir(path):
        raise ConfigError(f"{flag}={path!r} is not a directory")
    if not os.path.isfile(config_path):
        raise ConfigError(f"{flag}={path!r} is not a run directory (no {CONFIG_FILE})")
    try:
        with open(config_path) as f:
            data = json.load(f)
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ConfigError(f"{flag}={path!r}: {CONFIG_FILE} is corrupt ({err})") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{flag}={path!r}: {CONFIG_FILE} is corrupt (not a JSON object)")
    return data


def save_config(path: str, config: dict) -> None:
    write_json(os.path.join(path, CONFIG_FILE), config)


def truncate_metrics(path: str, last_env_step: int) -> list[dict]:
    """Keep the metrics records up to a checkpoint's step (atomically); return them.

    Records written after the checkpoint belong to chunks that the resumed run redoes; a
    line cut by a kill -9 ends what is kept, since everything after it is redone too.
    """
    from jaxrl_hb.store.metrics import read_metrics, records_until

    metrics_path = os.path.join(path, METRICS_FILE)
    if not os.path.exists(metrics_path):
        return []
    kept = records_until(read_metrics(metrics_path), last_env_step)
    # Cut in place at the end of the last kept line: it needs no free space, so it also
    # works on the full disk that stopped a run, and the kept lines are never rewritten.
    with open(metrics_path, "rb") as f:
        data = f.read()
    lines = data.split(b"\n")
    offset, seen = 0, 0
    for line in lines:
        if seen == len(kept):
            break
        offset += len(line) + 1
        seen += bool(line.strip())
    os.truncate(metrics_path, min(offset, len(data)))
    return kept


def existing_ancestor(path: str) -> str:
    """`path` itself if it exists, else its nearest existing parent directory."""
    path = os.path.abspath(path)
    while not os.path.exists(path):
        parent = os.path.dirname(path)
        if parent == path:
            break
        path = parent
    return path


def check_writable(path: str, flag: str = "out") -> None:
    """Refuse (one line) a run directory that cannot be created or written, by trying: a
    probe directory is made and removed in the nearest existing ancestor. Checks that read
    permissions lie on read-only mounts and pseudo filesystems (/proc), a write does not."""
    base = existing_ancestor(path)
    if not os.path.isdir(base):
        raise ConfigError(f"{flag}={path!r} cannot be created: {base!r} is not a directory")
    try:
        probe = tempfile.mkdtemp(prefix=".jaxrl_hb-write-test-", dir=base)
        os.rmdir(probe)
    except OSError as err:
        raise ConfigError(
            f"{flag}={path!r} cannot be created or written ({err.strerror or err} in {base!r})"
        ) from None


def size_on_disk(path: str) -> int:
    """Bytes of the files under `path` (0 if it does not exist)."""
    total = 0
    for root, _, files in os.walk(path):
        for name in files:
            try:
                total += os.path.getsize(os.path.join(root, name))
            except OSError:
                pass
    return total


def check_disk(path: str, checkpoint_bytes: int, keep: int, flag: str = "out") -> None:
    """Refuse a run whose checkpoints cannot fit on `path`'s filesystem, before it starts.

    A checkpoint holds the whole training state: its size grows as the replay fills, so
    the check is for full-replay checkpoints: `keep` kept plus one being written. What a
    resumed run already has on disk under checkpoints/ counts as room it reuses.
    """
    needed = (keep + 1) * checkpoint_bytes - size_on_disk(os.path.join(path, CHECKPOINT_DIR))
    free = shutil.disk_usage(existing_ancestor(path)).free
    if needed > free:
        raise ConfigError(
            f"{flag}={path!r}: needs ~{human_bytes(needed)} for {keep + 1} checkpoints "
            f"({keep} kept + 1 being written) of a full replay, "
            f"{human_bytes(free)} free on {existing_ancestor(path)!r}"
        )


def human_bytes(n: int) -> str:
    return f"{n / 2**30:.2f} GiB" if n >= 2**30 else f"{n / 2**20:.1f} MiB"
