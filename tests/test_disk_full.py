"""A disk that fills between two checkpoints, seen as a user sees it: the CLI in a fresh
process on a real tmpfs, judged by its exit status and by everything it prints to stderr.

orbax saves asynchronously; when one array's write fails, it closes the save's event loop
while tensorstore's other writes are still in flight, and each of those would print a
`RuntimeError: Event loop is closed` traceback. Only the one-line error may reach stderr,
and the run must stop at the failed save instead of training and logging another chunk.
"""

import json
import os
import subprocess
import sys

import pytest

from helpers import TINY_RUN, read_records

TESTS = os.path.dirname(os.path.abspath(__file__))  # the child imports helpers.fill_disk

pytestmark = pytest.mark.slow

# Runs `python -m jaxrl_hb.run ARGS` as __main__ (its own exit path included) after
# making the metrics write of env step 60 fill the filesystem once the checkpoint at 40
# is on disk, as another program writing to the same disk would. Prints "logged STEP"
# on stdout for every chunk whose records the run writes.
FILL_AFTER_STEP_60 = """
import os, runpy, sys
from jaxrl_hb.launch import train
from helpers import fill_disk

real_write = train.write_records

def write_then_fill(opened, records, step):
    print("logged", step, flush=True)
    real_write(opened, records, step)
    if step == 60:
        opened.manager.wait_until_finished()
        fill_disk(os.path.dirname(opened.plan.out))

train.write_records = write_then_fill
sys.argv = ["jaxrl_hb.run", *sys.argv[1:]]
runpy.run_module("jaxrl_hb.run", run_name="__main__")
"""


# A replay of 2.4 MiB of incompressible transitions: enough writes are in flight when the
# first fails that, unsilenced, about 60 tracebacks reach stderr.
BIG_REPLAY = ["--memory-size", "100000"]


def test_a_disk_filling_between_checkpoints_prints_one_line_and_stops_at_the_failed_save(
    small_fs,
):
    out = small_fs("32m") / "run"
    proc = subprocess.run(
        [sys.executable, "-c", FILL_AFTER_STEP_60, *TINY_RUN, *BIG_REPLAY, "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=600,
        env={**os.environ, "JAX_PLATFORMS": "cpu", "PYTHONPATH": TESTS},
    )
    assert proc.returncode == 4, proc.stderr[-3000:]
    lines = proc.stderr.splitlines()
    # Nothing but the run's own lines: its progress ("[ddpg probe seed 3] ...") and the
    # one error, last. No traceback of an abandoned write, before or after it.
    assert "Traceback" not in proc.stderr and "Event loop is closed" not in proc.stderr
    assert [line for line in lines if not line.startswith("[ddpg probe seed 3] ")] == [lines[-1]], (
        proc.stderr[-3000:]
    )
    assert lines[-1] == (
        "error: writing the checkpoint at env step 80 failed (No space left on device); "
        "the last good checkpoint (env step 40) is kept and metrics.jsonl is cut back to "
        f"it; free space and resume with: python -m jaxrl_hb.run --resume {out}"
    )
    # Stopped at the failed save (started after the chunk ending at 80): the next chunk
    # trained while it was written, but none of its records was written anywhere.
    assert proc.stdout.split() == ["logged", "20", "logged", "40", "logged", "60", "logged", "80"]
    assert [r["env_step"] for r in read_records(out)] == [20, 40]
    assert sorted(os.listdir(out / "checkpoints")) == ["40"]  # the partial save removed
    assert not (out / "eval.json").exists()
    assert json.loads((out / "config.json").read_text())["env"] == "probe"
