"""benchmarks/lane_throughput.py: the steady rate it reads from a run's records and the
comparisons it prints."""

import pytest

from benchmarks import common, lane_throughput


def test_the_steady_rate_is_lane_0s_from_its_second_record_to_its_last():
    records = [
        {"lane": 0, "env_step": 3000, "wall_time": 50.0},  # compile: left out
        {"lane": 1, "env_step": 3000, "wall_time": 50.0},
        {"lane": 0, "env_step": 6000, "wall_time": 60.0},
        {"lane": 0, "env_step": 12000, "wall_time": 80.0},
    ]
    assert lane_throughput.steady_rate(records) == pytest.approx(6000 / 20)


def test_a_later_preset_is_compared_with_the_first_at_the_same_lane_count():
    def row(preset, lanes, per_lane):
        return {
            "preset": preset,
            "lanes": lanes,
            "wall_s": 100.0,
            "env_steps_per_s_per_lane": per_lane,
            "env_steps_per_s": per_lane * lanes,
        }

    rows = [row("default", 1, 400.0), row("default", 3, 300.0)]
    rows += [row("crossq", 1, 200.0), row("crossq", 3, 120.0)]
    assert lane_throughput.describe(rows[1], rows) == (
        "  3 lanes:    300.0 env steps/s per lane,     900.0 in all (2.25x 1 lane); "
        "process wall 100 s"
    )
    assert lane_throughput.describe(rows[3], rows) == (
        "  3 lanes:    120.0 env steps/s per lane,     360.0 in all (1.80x 1 lane), "
        "0.40x default; process wall 100 s"
    )


def test_a_preset_entry_carries_its_settings_as_run_flags():
    assert lane_throughput.parse_spec("default") == ("default", [])
    assert lane_throughput.parse_spec("default:update_ratio=2;actor_hidden=64,64") == (
        "default",
        ["--update-ratio", "2", "--actor-hidden", "64,64"],
    )
    with pytest.raises(ValueError, match="'update_ratio' is not field=value"):
        lane_throughput.parse_spec("default:update_ratio")


@pytest.mark.parametrize(
    "spec, complaint",
    [
        ("default:update_ratio=2", None),
        ("default:update-ratio=2", None),  # as the run's flag spells it
        ("nope", "--presets 'nope': 'nope' is not a DDPG preset (one of ['crossq', 'default'])"),
        ("default:lr=1", "--presets 'default:lr=1': 'lr' is not a DDPG setting"),
        ("default:=2", "--presets 'default:=2': '=2' is not field=value"),
    ],
)
def test_a_bad_preset_entry_is_named_before_anything_runs(spec, complaint):
    fields = {"update_ratio", "batch_size"}
    assert common.variant_complaint(spec, "--presets", ["default", "crossq"], fields) == complaint
