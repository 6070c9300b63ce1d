# ruff: noqa: E501 (the HLO dump below keeps its lines as XLA writes them)
"""benchmarks/chunk_profile.py's parsing: trace ops named by their optimized-HLO
instruction, and the run flags that give the one DQN lane it profiles."""

import gzip
import json

import pytest

from benchmarks import chunk_profile
from benchmarks.common import dqn_lane_config
from jaxrl_hb.core.errors import ConfigError

# A trimmed XLA CPU dump: an entry calling one fusion whose body holds the jax ops
# (dump lines are long).
HLO = """HloModule jit_run_chunk, is_scheduled=true

%fused_computation.3 (param_0: u8[16,4,84,84]) -> f32[16,84,84,4] {
  %param_0 = u8[16,4,84,84]{3,2,1,0} parameter(0)
  %convert.1 = f32[16,4,84,84]{3,2,1,0} convert(%param_0), metadata={op_name="jit(run_chunk)/convert_element_type"}
  %transpose.2 = f32[16,84,84,4]{2,1,3,0} transpose(%convert.1), dimensions={0,2,3,1}, metadata={op_name="jit(run_chunk)/transpose"}
  ROOT %copy.3 = f32[16,84,84,4]{3,2,1,0} copy(%transpose.2)
}

ENTRY %main.9 (x.1: u8[16,4,84,84]) -> f32[16,84,84,4] {
  %x.1 = u8[16,4,84,84]{3,2,1,0} parameter(0), metadata={op_name="state.buffer"}
  ROOT %transpose_copy_fusion.12 = f32[16,84,84,4]{3,2,1,0} fusion(%x.1), kind=kLoop, calls=%fused_computation.3
}
"""


def test_ops_are_named_by_kind_shape_and_fused_jax_operations():
    instructions, computations = chunk_profile.parse_hlo(HLO)
    assert set(computations) == {"fused_computation.3", "main.9"}
    name = chunk_profile.op_signature("transpose_copy_fusion.12", instructions, computations)
    assert name == "transpose_copy f32[16,84,84,4] [convert_element_type, transpose]"
    # An op the dump does not hold (the host callback) keeps its kind alone
    assert chunk_profile.op_signature("io_callback.30", instructions, computations) == "io_callback"


def test_trace_times_sum_per_op_over_the_traced_calls(tmp_path):
    def event(name, ts, dur, op=None):
        args = {"hlo_module": "jit_run_chunk", "hlo_op": op} if op else {}
        return {"ph": "X", "name": name, "ts": ts, "dur": dur, "args": args}

    events = [
        event("PjitFunction(run_chunk)", 0, 1000),
        event("transpose_copy_fusion.12", 10, 300, "transpose_copy_fusion.12"),
        event("PjitFunction(run_chunk)", 2000, 1500),
        event("transpose_copy_fusion.12", 2010, 200, "transpose_copy_fusion.12"),
        event("io_callback.30", 2300, 50, "io_callback.30"),
    ]
    path = tmp_path / "t.trace.json.gz"
    with gzip.open(path, "wt") as f:
        json.dump({"traceEvents": events}, f)
    totals, span = chunk_profile.op_times(str(path))
    assert span == pytest.approx(3.5e-3)  # first call's start to the last call's end
    assert totals[("jit_run_chunk", "transpose_copy_fusion.12")] == pytest.approx(5e-4)
    rows = chunk_profile.by_signature(totals, HLO, "jit_run_chunk")
    key = "transpose_copy f32[16,84,84,4] [convert_element_type, transpose]"
    assert rows[key] == (pytest.approx(5e-4), 1)
    assert rows["io_callback"] == (pytest.approx(5e-5), 1)


def test_run_flags_give_the_runs_config_and_refuse_what_is_not_one_dqn_lane():
    config, overrides = dqn_lane_config(["--batch-size", "16", "--lr", "1e-4", "--no-dueling"])
    assert (config.algo, config.preset) == ("dqn", "default")
    assert (config.batch_size, config.lr, config.dueling) == (16, 1e-4, False)
    assert overrides == {"algo": "dqn", "batch_size": 16, "lr": 1e-4, "dueling": False}

    with pytest.raises(ConfigError, match="algo='ddpg' is invalid"):
        dqn_lane_config(["--algo", "ddpg"])
    with pytest.raises(ConfigError, match="a sweep is invalid here"):
        dqn_lane_config(["--lr", "1e-4,3e-4"])
    with pytest.raises(ConfigError, match="resume="):
        dqn_lane_config(["--resume", "some/run"])
    with pytest.raises(ConfigError, match="batch-size=0 is invalid"):
        dqn_lane_config(["--batch-size", "0"])
