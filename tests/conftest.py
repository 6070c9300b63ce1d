"""Test setup: JAX on CPU, warnings from optional GPU back ends kept quiet, and one
persistent compilation cache for the whole session.

Many tests run the CLI in subprocesses with the same tiny config; the cache lets the
second and later processes load the compiled chunk instead of compiling it again
(programs with host callbacks, i.e. DQN's, are never cached, which JAX handles itself).
"""

import os
import tempfile

os.environ.setdefault("JAX_PLATFORMS", "cpu")
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault(
    "JAX_COMPILATION_CACHE_DIR", tempfile.mkdtemp(prefix="jaxrl_hb-test-jit-cache-")
)
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "1")
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES", "0")


import pytest  # noqa: E402  (after the environment above is set)

# Fixtures that train through the CLI: their users are `slow` like the CLI tests.
CLI_RUN_FIXTURES = {"sweep_and_single", "sweep_dir", "finished_run"}


def pytest_collection_modifyitems(items):
    """Keep the tests that share a module- or session-scoped fixture on one xdist worker.

    The suite runs on two workers (`-n 2 --dist loadgroup` in pyproject.toml): XLA
    compiles on one thread, so a second process keeps the other core busy. A shared
    fixture (the CLI run, the 8-lane sweep) is built once per worker that needs it, so
    its users are grouped under the fixture's name; every other test goes anywhere.
    """
    for item in items:
        if CLI_RUN_FIXTURES & set(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.slow)
        definitions = getattr(item, "_fixtureinfo", None)
        if definitions is None:
            continue
        for name, defs in definitions.name2fixturedefs.items():
            ours = defs[-1].baseid.startswith("tests")  # not pytest's own tmp_path_factory
            if ours and defs[-1].scope in ("module", "session"):
                item.add_marker(pytest.mark.xdist_group(name))
                break


@pytest.fixture(scope="session")
def sweep_and_single(tmp_path_factory):
    """An 8-lane DDPG sweep and the single run equal to its lane 5 (several files use them)."""
    from jaxrl_hb.launch.train import main

    from helpers import SWEEP, TINY

    root = tmp_path_factory.mktemp("sweep")
    assert main([*TINY, *SWEEP, "--out", str(root / "sweep")]) == 0
    single = ["--gamma", "0.9", "--memory-size", "500", "--seed", "1"]
    assert main([*TINY, *single, "--out", str(root / "single")]) == 0
    return root / "sweep", root / "single"
