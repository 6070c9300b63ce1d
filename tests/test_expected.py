"""The end-of-run line that says what a healthy run of the preset scores (measured)."""

import dataclasses

from jaxrl_hb import algos
from jaxrl_hb.launch import results as evaluation
from jaxrl_hb.launch.config import from_preset


def test_expected_return_is_stated_only_for_the_presets_own_settings(monkeypatch):
    entry = algos.ALGOS["ddpg"]
    table = {("default", 152_000): "about 2,000 (3 seeds: 1,500-2,500)"}
    monkeypatch.setitem(algos.ALGOS, "ddpg", entry._replace(expected_returns=table))
    config = from_preset("default", algo="ddpg", seed=4, out="/tmp/x", total_steps=150_000)
    line = evaluation.expected_return_line(config, 152_000)
    assert line == (
        "expected: a healthy run of --preset default scores about 2,000 (3 seeds: "
        "1,500-2,500) at 152,000 env steps (far below that, something is wrong)"
    )
    assert evaluation.expected_return_line(config, 100_000) is None  # not measured there
    # What a run records, and where, is not what it learns: the line stays.
    recorded = dataclasses.replace(config, eval_every=9_000, eval_episodes=3, video_every=0)
    assert evaluation.expected_return_line(recorded, 152_000) == line
    tuned = dataclasses.replace(config, gamma=0.9)
    assert evaluation.expected_return_line(tuned, 152_000) is None  # not the preset's run
    paper = from_preset("paper", algo="ddpg")
    assert evaluation.expected_return_line(paper, 152_000) is None


def test_every_stated_expectation_names_a_real_preset():
    for name, entry in algos.ALGOS.items():
        for preset, steps in entry.expected_returns:
            assert preset in entry.presets, (name, preset)
            assert steps % from_preset(preset, algo=name).env_steps_per_chunk == 0


def test_the_dqn_default_states_its_breakout_score_and_nothing_for_another_env():
    config = from_preset("default", algo="dqn", out="/tmp/x")
    assert config.total_steps == 100_000  # the README's DQN command: the measured budget
    line = evaluation.expected_return_line(config, 100_000)
    assert line.startswith("expected: a healthy run of --preset default scores about 21 (")
    # The former default keeps its own measured line.
    former = from_preset("data-efficient", algo="dqn", out="/tmp/x")
    assert evaluation.expected_return_line(former, 100_000).startswith(
        "expected: a healthy run of --preset data-efficient scores about 16 ("
    )
    # Measured on Breakout only: another env of the same preset gets no expectation.
    other = dataclasses.replace(config, env="pixel-probe")
    assert evaluation.expected_return_line(other, 100_000) is None


def test_the_ddpg_default_and_the_one_it_replaced_state_their_own_measured_scores():
    # The README's first command runs the default's budget, where its line was measured.
    for preset, steps, score in (
        ("default", 105_000, "3,150"),
        ("crossq128-avg", 150_000, "3,200"),
    ):
        config = from_preset(preset, algo="ddpg", out="/tmp/x")
        assert config.total_steps == steps
        line = evaluation.expected_return_line(config, steps)
        assert line.startswith(
            f"expected: a healthy run of --preset {preset} scores about {score} ("
        )
        assert evaluation.expected_return_line(config, steps + 15_000) is None
