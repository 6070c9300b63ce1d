"""Test setup: JAX on CPU, warnings from optional GPU back ends kept quiet, one
persistent compilation cache for the whole test run, and the finished tiny runs that
several files read.

Many tests run the CLI with the same tiny config on the probe env (`helpers.TINY`); the
cache lets the second and later runs load the compiled chunk instead of compiling it
again (programs with host callbacks, i.e. DQN's, are never cached, which JAX handles
itself).
"""

import os
import subprocess
import tempfile

os.environ.setdefault("JAX_PLATFORMS", "cpu")
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault(
    "JAX_COMPILATION_CACHE_DIR", tempfile.mkdtemp(prefix="jaxrl_hb-test-jit-cache-")
)
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "1")
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES", "0")


import compile_time  # noqa: E402
import pytest  # noqa: E402  (after the environment above is set)

if os.environ.get(compile_time.REPORT_ENV):
    compile_time.install()

    @pytest.hookimpl(hookwrapper=True)
    def pytest_runtest_protocol(item, nextitem):
        """Record each test's wall and compile time (compile_time.py)."""
        start = compile_time.start_test()
        yield
        compile_time.finish_test(item.nodeid, start)


# Fixtures that train through the CLI: their users are `slow` like the CLI tests.
CLI_RUN_FIXTURES = {"sweep_and_single", "ddpg_run", "dqn_run", "hopper_run"}
# Suite-scoped fixtures whose users share one xdist worker (pytest_collection_modifyitems).
GROUPED = {"sweep_and_single", "dqn_run"}


def pytest_collection_modifyitems(items):
    """Keep the tests that share a module-scoped fixture on one xdist worker.

    The suite runs on two workers (`-n 2 --dist loadgroup` in pyproject.toml): XLA
    compiles on one thread, so a second process keeps the other core busy. A module
    fixture (a host-loop training, a real-env run) is built once for its file, so its
    users are grouped under the fixture's name. So are the users of the suite-scoped fixtures
    in GROUPED (20-40 s to build, measured, and used by a few tests): built once, not once
    per worker. `ddpg_run`'s many users spread over both workers instead, each worker
    building it once if it needs it.
    """
    for item in items:
        if CLI_RUN_FIXTURES & set(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.slow)
        definitions = getattr(item, "_fixtureinfo", None)
        if definitions is None:
            continue
        for name, defs in definitions.name2fixturedefs.items():
            ours = defs[-1].baseid.startswith("tests")  # not pytest's own tmp_path_factory
            if ours and (defs[-1].scope == "module" or name in GROUPED):
                item.add_marker(pytest.mark.xdist_group(name))
                break


@pytest.fixture(scope="session")
def ddpg_run(tmp_path_factory):
    """One finished tiny DDPG run on the probe env, through the CLI in a subprocess, with
    training videos: (out, cmd, proc). Read-only: a test that changes it copies it first
    (`shutil.copytree` to its tmp_path)."""
    from helpers import TINY_RUN, run_cli

    out = tmp_path_factory.mktemp("ddpg-run") / "run"
    args = [*TINY_RUN, "--video-every", "60", "--out", str(out)]  # every 3 chunks of 20
    proc = run_cli(*args)
    return out, args, proc


@pytest.fixture(scope="session")
def dqn_run(tmp_path_factory):
    """One finished tiny DQN run on the pixel probe, through the CLI in a subprocess, with
    training videos: (out, args, proc). Read-only, as `ddpg_run`."""
    from helpers import DQN_TINY, run_cli

    out = tmp_path_factory.mktemp("dqn-run") / "run"
    args = [*DQN_TINY, "--seed", "5", "--video-every", "48", "--out", str(out)]  # 6 chunks of 8
    proc = run_cli(*args)
    return out, args, proc


@pytest.fixture(scope="session")
def sweep_and_single(tmp_path_factory):
    """An 8-lane DDPG sweep on the probe env and the single run equal to its lane 5."""
    from jaxrl_hb.launch.train import main

    from helpers import SWEEP, TINY

    root = tmp_path_factory.mktemp("sweep")
    assert main([*TINY, *SWEEP, "--out", str(root / "sweep")]) == 0
    single = ["--gamma", "0.9", "--memory-size", "500", "--seed", "1"]
    assert main([*TINY, *single, "--out", str(root / "single")]) == 0
    return root / "sweep", root / "single"


@pytest.fixture
def refuse_training(monkeypatch):
    """For the bad-input tests: an input the checks let through fails at once, instead of
    training the preset it named (a default run takes 20-35 min)."""
    from jaxrl_hb.launch import train

    def accepted(plan):
        raise AssertionError(f"the input was accepted: it would train {plan.config.preset}")

    monkeypatch.setattr(train, "train_run", accepted)


@pytest.fixture
def small_fs(tmp_path):
    """mount(size) -> a fresh tmpfs of `size` under tmp_path (skipped where mounting is
    not allowed: it needs root, which CI has)."""
    mounted = []

    def mount(size: str, options: str = ""):
        point = tmp_path / f"fs{len(mounted)}"
        point.mkdir()
        # huge=never: where the kernel's tmpfs default is huge pages, every small file
        # would take 2 MiB and a checkpoint's dozens of files fill the disk by themselves.
        opts = f"size={size},huge=never" + (f",{options}" if options else "")
        proc = subprocess.run(
            ["mount", "-t", "tmpfs", "-o", opts, "tmpfs", str(point)], capture_output=True
        )
        if proc.returncode != 0:
            pytest.skip(f"cannot mount a tmpfs here: {proc.stderr.decode().strip()[:200]}")
        mounted.append(point)
        return point

    yield mount
    for point in mounted:
        subprocess.run(["umount", "-l", str(point)], capture_output=True)
