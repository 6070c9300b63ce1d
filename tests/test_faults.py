"""Faults from the machine, not the user: an unwritable or too small run directory is
refused before the run starts; a write that fails mid-run stops it cleanly (exit 4, one
line, the last good checkpoint kept, metrics cut back to it) and `--resume` then finishes
it bit-identically; one writer per run directory."""

import errno
import json
import os
import shutil

import pytest

from jaxrl_hb.launch import evaluate
from jaxrl_hb.launch.train import EXIT_WRITE_FAILED, main
from jaxrl_hb.store import lock as runlock
from jaxrl_hb.store import rundir

from helpers import TINY, TINY_RUN, fill_disk, read_records

# Trains tiny runs in-process through the CLI's main.
pytestmark = pytest.mark.slow


def _records(run_dir):
    return read_records(run_dir)


def _returns(run_dir):
    return json.loads((run_dir / "eval.json").read_text())["returns"]


def _error_line(capsys) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err, err[-3000:]
    errors = [line for line in err.splitlines() if line.startswith("error: ")]
    assert len(errors) == 1, err[-3000:]
    return errors[0]


@pytest.fixture
def uninterrupted(ddpg_run):
    """The shared finished run of TINY_RUN (read only): what every faulted run of the
    same flags must end equal to once resumed."""
    out, _, proc = ddpg_run
    assert proc.returncode == 0, proc.stderr[-2000:]
    return out


def _assert_stopped_cleanly(out, kept_step: int, line: str):
    assert f"the last good checkpoint (env step {kept_step}) is kept" in line, line
    assert f"resume with: python -m jaxrl_hb.run --resume {out}" in line, line
    assert _records(out)[-1]["env_step"] == kept_step  # metrics cut back to the checkpoint
    leftovers = [n for n in os.listdir(out / "checkpoints") if not n.isdigit()]
    assert leftovers == [], leftovers  # the partial *-tmp checkpoint is gone
    assert not (out / runlock.LOCK_FILE).exists()


def test_an_injected_enospc_stops_cleanly_and_resume_finishes_bit_identically(
    uninterrupted, tmp_path, monkeypatch, capsys
):
    from jaxrl_hb.store import checkpoint

    real_save, calls = checkpoint.save, []

    def failing_save(manager, step, state):
        calls.append(step)
        if len(calls) == 2:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real_save(manager, step, state)

    out = tmp_path / "run"
    monkeypatch.setattr(checkpoint, "save", failing_save)
    assert main([*TINY_RUN, "--out", str(out)]) == EXIT_WRITE_FAILED
    line = _error_line(capsys)
    assert line.startswith("error: writing the checkpoint at env step 80 failed (No space left")
    _assert_stopped_cleanly(out, 40, line)

    monkeypatch.setattr(checkpoint, "save", real_save)
    assert main(["--resume", str(out)]) == 0
    assert _records(out) == _records(uninterrupted)
    assert _returns(out) == _returns(uninterrupted)


def test_a_disk_that_fills_mid_run_stops_it_cleanly_and_resume_finishes_it(
    uninterrupted, small_fs, monkeypatch, capsys
):
    from jaxrl_hb.launch import train as run

    disk = small_fs("32m")
    out = disk / "run"
    real_write = run.write_records

    def write_then_fill(opened, records, step):
        real_write(opened, records, step)
        if step == 60:  # after the checkpoint at 40 is on disk: something else fills it
            opened.manager.wait_until_finished()
            fill_disk(disk)

    monkeypatch.setattr(run, "write_records", write_then_fill)
    assert main([*TINY_RUN, "--out", str(out)]) == EXIT_WRITE_FAILED
    line = _error_line(capsys)
    assert "failed (No space left on device); " in line, line
    _assert_stopped_cleanly(out, 40, line)

    os.remove(disk / "ballast")
    monkeypatch.setattr(run, "write_records", real_write)
    assert main(["--resume", str(out)]) == 0
    assert _records(out) == _records(uninterrupted)
    assert _returns(out) == _returns(uninterrupted)


def test_a_filesystem_too_small_for_the_checkpoints_is_refused_before_start(small_fs, capsys):
    disk = small_fs("256k")
    # 20,000 probe transitions: ~0.4 MiB of replay in each checkpoint
    assert main([*TINY, "--memory-size", "20000", "--out", str(disk / "run")]) == 2
    line = _error_line(capsys)
    assert "needs ~" in line and "for 4 checkpoints (3 kept + 1 being written)" in line, line
    assert "free on" in line and not (disk / "run").exists()


def test_an_unwritable_out_is_refused_in_one_line(small_fs, capsys):
    assert main([*TINY, "--out", "/proc/x"]) == 2
    assert "out='/proc/x' cannot be created or written" in _error_line(capsys)
    read_only = small_fs("1m", "ro")
    assert main([*TINY, "--out", str(read_only / "run")]) == 2
    line = _error_line(capsys)
    assert "cannot be created or written (Read-only file system" in line, line


def test_one_writer_per_run_directory(uninterrupted, tmp_path, capsys):
    run_dir = tmp_path / "live"
    shutil.copytree(uninterrupted, run_dir)
    lock = runlock.RunLock(str(run_dir))  # as a live run holds it
    try:
        held_by = f"is in use by a live run (pid {os.getpid()} on "
        assert main(["--resume", str(run_dir)]) == 2
        assert held_by in _error_line(capsys)
        assert main([*TINY_RUN, "--out", str(run_dir), "--force"]) == 2
        assert held_by in _error_line(capsys)
        assert (run_dir / "eval.json").exists()  # nothing of the live run was touched
        (run_dir / "checkpoints" / "120.orbax-checkpoint-tmp-1").mkdir()
        assert evaluate.main([str(run_dir), "--step", "120", "--no-video"]) == 2
        assert "still being written by the live run" in _error_line(capsys)
    finally:
        lock.release()
    assert runlock.holder(str(run_dir)) is None and not (run_dir / runlock.LOCK_FILE).exists()


def test_a_stale_lock_of_a_killed_run_is_taken_over(tmp_path):
    (tmp_path / runlock.LOCK_FILE).write_text(json.dumps({"pid": 999999, "host": "gone"}))
    assert runlock.holder(str(tmp_path)) is None  # no live process holds it
    rundir.check_out(str(tmp_path), force=False)  # only a dead run's lock: a new run may go
    lock = runlock.RunLock(str(tmp_path))
    assert lock.stale == {"pid": 999999, "host": "gone"}
    assert json.loads((tmp_path / runlock.LOCK_FILE).read_text())["pid"] == os.getpid()
    lock.release()


def test_a_failed_plot_or_video_is_a_warning_and_the_run_finishes(
    uninterrupted, tmp_path, monkeypatch, capsys
):
    from jaxrl_hb.analysis import plots
    from jaxrl_hb.store import video

    def broken(*args, **kwargs):
        raise OSError(errno.EIO, os.strerror(errno.EIO))

    monkeypatch.setattr(plots, "plot_run", broken)
    monkeypatch.setattr(video, "write_mp4", broken)
    out = tmp_path / "run"
    assert main([*TINY_RUN, "--out", str(out), "--video-every", "60"]) == 0
    err = capsys.readouterr().err
    assert "warning: drawing the plots failed (OSError: [Errno 5] Input/output error)" in err
    assert "warning: the video failed" in err
    assert _records(out) == _records(uninterrupted)  # training and its records unchanged
    assert (out / "eval.json").exists() and not (out / "videos").exists()


def test_a_failed_metrics_write_stops_cleanly_and_resume_finishes_bit_identically(
    uninterrupted, tmp_path, monkeypatch, capsys
):
    from jaxrl_hb.store import writers as run_logging

    real_write, writes = run_logging.JsonlWriter.write, []

    def failing_write(self, record):
        writes.append(record["env_step"])
        if record["env_step"] == 60:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real_write(self, record)

    out = tmp_path / "run"
    monkeypatch.setattr(run_logging.JsonlWriter, "write", failing_write)
    assert main([*TINY_RUN, "--out", str(out)]) == EXIT_WRITE_FAILED
    line = _error_line(capsys)
    assert line.startswith("error: writing metrics at env step 60 failed (No space left"), line
    _assert_stopped_cleanly(out, 40, line)

    monkeypatch.setattr(run_logging.JsonlWriter, "write", real_write)
    assert main(["--resume", str(out)]) == 0
    assert _records(out) == _records(uninterrupted)
