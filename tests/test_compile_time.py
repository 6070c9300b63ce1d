"""The suite's compile-time record (compile_time.py) counts what this process compiles."""

import json

import compile_time
import jax
import jax.numpy as jnp
import numpy as np
from jax._src import monitoring  # the public module has no unregister


def test_a_fresh_jit_is_recorded_as_one_compile_with_its_times(tmp_path, monkeypatch):
    report = tmp_path / "report.jsonl"
    monkeypatch.setenv(compile_time.REPORT_ENV, str(report))
    monkeypatch.setattr(compile_time, "_current", {})
    # The suite may run with the record on, its listener already registered.
    registered = compile_time.listen in monitoring.get_event_duration_listeners()
    if not registered:
        monitoring.register_event_duration_secs_listener(compile_time.listen)
    try:
        x = jnp.asarray(np.arange(7.0, dtype=np.float32))  # a transfer, not a compile
        start = compile_time.start_test()
        # A function of its own, so no cache of this process has it compiled.
        jax.jit(lambda x: jnp.sin(x) * 3.25 + 0.5)(x).block_until_ready()
        compile_time.finish_test("tests/x.py::a", start)
        compile_time.start_test()
        compile_time.finish_test("tests/x.py::b", start)
    finally:
        if not registered:
            monitoring.unregister_event_duration_listener(compile_time.listen)
    first, second = (json.loads(line) for line in report.read_text().splitlines())
    assert first["test"] == "tests/x.py::a" and first["compiles"] == 1
    assert first["compile_s"] > 0 and first["trace_s"] > 0 and first["lower_s"] > 0
    assert first["wall_s"] >= first["compile_s"]
    assert second["compiles"] == 0 and second["compile_s"] == 0.0
