"""What a run config says about its preset: `off_preset`, the settings its flags changed."""

import dataclasses

import pytest

from jaxrl_hb.launch.config import PRESETS, from_json_dict, from_preset, off_preset, to_json_dict


@pytest.mark.parametrize(
    "algo, preset", [(algo, name) for algo, presets in PRESETS.items() for name in presets]
)
def test_a_preset_as_it_is_changes_nothing(algo, preset):
    assert off_preset(from_preset(preset, algo=algo)) == {}


def test_the_changed_settings_are_named_with_their_values_and_identity_is_not():
    config = from_preset(
        "data-efficient", algo="dqn", batch_size=8, train_updates=2, reset_every=40_000, seed=5
    )
    config = dataclasses.replace(config, total_steps=1234, seeds=3, out="/tmp/x", force=True)
    assert off_preset(config) == {"batch_size": 8, "train_updates": 2, "reset_every": 40_000}


def test_a_setting_set_to_its_preset_value_is_not_a_change():
    batch = PRESETS["dqn"]["default"]["batch_size"]
    assert off_preset(from_preset("default", algo="dqn", batch_size=batch)) == {}


def test_it_reads_the_same_from_a_config_json_record():
    config = from_preset("default", algo="ddpg", gamma=0.9, seed=2)
    assert off_preset(from_json_dict(to_json_dict(config))) == {"gamma": 0.9}


def test_the_faults_guide_quotes_the_error_an_unknown_preset_gets():
    """docs/guides/faults.md shows a user the one line `--preset fancy` gets; the list it
    quotes is the presets each algorithm has now."""
    from pathlib import Path

    from jaxrl_hb.core.errors import ConfigError

    guide = (Path(__file__).resolve().parent.parent / "docs/guides/faults.md").read_text()
    for algo in ("ddpg", "dqn"):
        with pytest.raises(ConfigError) as error:
            from_preset("fancy", algo=algo)
        listed = str(error.value).split("must be one of ", 1)[1]
        assert listed == str(sorted(PRESETS[algo]))
        assert f"`{listed}`" in guide or f"`{error.value}`" in guide
