"""One writer per run directory: a lock file (`run.lock`, holding pid and host) under an
`fcntl.flock` that the kernel drops when its process dies.

A live run holds the lock from before its directory is filled until it exits. A second
`run --force`, `run --resume`, or `evaluate` of a checkpoint still being written, sees
the lock held and is refused in one line naming the holder. A lock file whose flock is
free was left by a killed run (its pid is gone): the next run takes it over and says so.
"""

import fcntl
import json
import os
import socket

from jaxrl_hb.core.errors import ConfigError

LOCK_FILE = "run.lock"
UNKNOWN_OWNER = {"pid": "?", "host": "?"}  # a holder whose lock file is not yet written


def lock_path(run_dir: str) -> str:
    return os.path.join(run_dir, LOCK_FILE)


def holder(run_dir: str) -> dict | None:
    """{"pid", "host"} of the live process holding `run_dir`, or None if no one does.

    Read-only: probes the flock with a non-blocking shared lock and releases it at once.
    """
    path = lock_path(run_dir)
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            return _read(path) or UNKNOWN_OWNER
        fcntl.flock(fd, fcntl.LOCK_UN)
        return None
    finally:
        os.close(fd)


def refuse_if_live(run_dir: str, what: str) -> None:
    """Raise the one-line ConfigError if a live process holds `run_dir`; `what` names the
    argument, e.g. "out" or "resume"."""
    owner = holder(run_dir)
    if owner is not None:
        raise in_use(run_dir, what, owner)


def in_use(run_dir: str, what: str, owner: dict) -> ConfigError:
    """The one-line error naming the live run that holds `run_dir`."""
    return ConfigError(
        f"{what}={run_dir!r} is in use by a live run (pid {owner['pid']} on "
        f"{owner['host']}, {LOCK_FILE}): wait for it to finish or stop it first"
    )


class RunLock:
    """Hold `run_dir` for this process; `stale` tells whether a dead run's lock was taken."""

    def __init__(self, run_dir: str):
        os.makedirs(run_dir, exist_ok=True)
        path = lock_path(run_dir)
        previous = _read(path)
        self._fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(self._fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(self._fd)
            raise in_use(run_dir, "out", _read(path) or UNKNOWN_OWNER) from None
        self.stale = previous  # a lock file nobody held: its run was killed
        os.ftruncate(self._fd, 0)
        os.write(self._fd, json.dumps({"pid": os.getpid(), "host": socket.gethostname()}).encode())
        os.fsync(self._fd)
        self.path = path

    def release(self) -> None:
        """Unlock and remove the lock file (a finished or stopped run leaves none)."""
        if self._fd is None:
            return
        try:
            os.unlink(self.path)
        except OSError:
            pass
        fcntl.flock(self._fd, fcntl.LOCK_UN)
        os.close(self._fd)
        self._fd = None


def _read(path: str) -> dict | None:
    try:
        with open(path) as f:
            return json.loads(f.read() or "null")
    except (OSError, ValueError):
        return None
