"""An opt-in record of the suite's time spent compiling, test by test.

With `JAXRL_HB_COMPILE_REPORT=PATH` set, conftest.py registers `listen` with JAX's
monitoring events and wraps each test's run protocol (setup, call and teardown) in
`start_test` and `finish_test`, which append one JSON line to PATH per test:

    {"test": nodeid, "wall_s": ..., "trace_s": ..., "lower_s": ..., "compile_s": ..., "compiles": n}

`trace_s` is tracing to a jaxpr, `lower_s` lowering it to StableHLO, `compile_s` XLA's
backend compile (persistent-cache hits included, which take milliseconds). Only this
process's compiles count: a test that trains through a subprocess shows its wall time
with little compile time. Module- and suite-scoped fixtures count in the first test that
builds them. `benchmarks/suite_compile_time.py PATH` summarises a report.

Both xdist workers append to the same file; each line is one `write` of well under
PIPE_BUF bytes to a file opened with O_APPEND, so lines never interleave.
"""

import json
import os
import time

EVENTS = {
    "/jax/core/compile/jaxpr_trace_duration": "trace_s",
    "/jax/core/compile/jaxpr_to_mlir_module_duration": "lower_s",
    "/jax/core/compile/backend_compile_duration": "compile_s",
}
REPORT_ENV = "JAXRL_HB_COMPILE_REPORT"

_current: dict[str, float] = {}


def listen(event: str, duration_secs: float, **_kwargs) -> None:
    """A JAX event-duration listener: adds a compile stage's seconds to the current test."""
    field = EVENTS.get(event)
    if field is None:
        return
    _current[field] = _current.get(field, 0.0) + duration_secs
    if field == "compile_s":
        _current["compiles"] = _current.get("compiles", 0) + 1


def install() -> None:
    import jax

    jax.monitoring.register_event_duration_secs_listener(listen)


def start_test() -> float:
    """Zero the current test's compile times; its start on the wall clock."""
    _current.clear()
    return time.perf_counter()


def finish_test(nodeid: str, start: float) -> None:
    """Append the test's wall time since `start` and its compile times to the report."""
    row = {"test": nodeid, "wall_s": round(time.perf_counter() - start, 3)}
    for field in ("trace_s", "lower_s", "compile_s"):
        row[field] = round(_current.get(field, 0.0), 3)
    row["compiles"] = int(_current.get("compiles", 0))
    line = (json.dumps(row) + "\n").encode()
    fd = os.open(os.environ[REPORT_ENV], os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        os.write(fd, line)
    finally:
        os.close(fd)
