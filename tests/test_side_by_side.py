"""benchmarks/side_by_side.py: the comparison it prints, the workers it starts, and its
one-line refusals before any worker compiles."""

import os

import pytest

from benchmarks import side_by_side
from tests.test_scripts import one_line_error, run_script


def test_the_summary_compares_the_pinned_total_with_the_one_process_medians():
    got = side_by_side.side_summary([20.0, 22.0, 30.0], [[13.0, 14.0, 15.0], [12.0, 11.0, 16.0]])
    assert got["one_process"] == 22.0
    assert got["pinned_each"] == [14.0, 12.0]
    assert got["pinned_total"] == 26.0
    assert got["ratio"] == pytest.approx(26.0 / 22.0)
    assert side_by_side.summary_line("2 pinned", got) == (
        "2 pinned: 14.0 + 12.0 = 26.0 agent steps/s, 1.18x one process (22.0)"
    )


def test_a_worker_gets_the_timing_and_the_run_flags():
    class Args:
        chunks, repeats = 7, 3

    command = side_by_side.worker_command("/tmp/ready", 2, Args, ["--batch-size", "16"])
    assert command[1] == os.path.abspath(side_by_side.__file__)
    assert command[2:] == [
        "--worker",
        "--ready-dir",
        "/tmp/ready",
        "--chunks",
        "7",
        "--repeats",
        "3",
        "--processes",
        "2",
        "--batch-size",
        "16",
    ]


@pytest.mark.parametrize(
    "args, message",
    [
        (["--processes", "99"], "--processes 99 is invalid: must be 1.."),
        (["--chunks", "0"], "--chunks 0 is invalid: must be a positive integer"),
        (["--rounds", "0"], "--rounds 0 is invalid: must be a positive integer"),
        (["--batch-size", "0"], "batch-size=0 is invalid: must be a positive integer"),
        (["--algo", "ddpg"], "algo='ddpg' is invalid"),
    ],
)
def test_bad_input_is_refused_in_one_line(tmp_path, args, message):
    assert message in one_line_error(run_script("benchmarks/side_by_side.py", *args, cwd=tmp_path))
