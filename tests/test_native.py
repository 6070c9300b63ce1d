"""Policies played in gymnasium's own envs (`evaluate --native`): native MuJoCo Hopper-v5,
Walker2d-v5 and HalfCheetah-v5, and ALE games (Breakout, Pong, Freeway) preprocessed as
training plays them. The policies are freshly built agents written as policy files, so
nothing here compiles MJX."""

import json

import gymnasium as gym
import numpy as np
import pytest

import jaxrl_hb
from jaxrl_hb.core.errors import ConfigError
from jaxrl_hb.launch import evaluate, native, policy
from jaxrl_hb.launch.config import from_preset, to_json_dict
from jaxrl_hb.store import policy_file


def _fresh_policy(tmp_path, **config):
    """An exported policy of a freshly built agent of `config` (no training)."""
    lane = from_preset("default", **config)
    agent, state = policy.initial_agent(lane)
    spec = policy.make_spec(lane, 0)
    leaves = policy.greedy_leaves(agent, state, spec)
    manifest = {"spec": spec.to_json(), "config": to_json_dict(lane)}
    policy_file.write(str(tmp_path / "pol"), leaves, manifest)
    return jaxrl_hb.load_policy(tmp_path / "pol")


class Recorder(gym.Wrapper):
    """Records the actions the env receives and the lives after each step."""

    def __init__(self, env):
        super().__init__(env)
        self.actions, self.lives = [], []

    def step(self, action):
        out = self.env.step(action)
        self.actions.append(int(np.asarray(action).reshape(-1)[0]) if np.ndim(action) else action)
        self.lives.append(out[4].get("lives"))
        return out


MUJOCO_NATIVE = [
    ("hopper", "Hopper-v5", 2),
    ("walker2d", "Walker2d-v5", 2),
    ("halfcheetah", "HalfCheetah-v5", 1),
]


@pytest.mark.parametrize("env, gym_id, episodes", MUJOCO_NATIVE)
def test_mujoco_native_play_is_gymnasiums_v5_with_the_policy_actions(
    tmp_path, env, gym_id, episodes
):
    agent = _fresh_policy(tmp_path, algo="ddpg", env=env)
    played = native.evaluate_native(agent, episodes=episodes, seed=7)
    # The same episodes by hand in plain gymnasium: same seeds, the policy's actions.
    for index, episode in enumerate(played):
        reference = gym.make(gym_id)
        obs, _ = reference.reset(seed=7 + index)
        score, length, done = 0.0, 0, False
        while not done:
            obs, reward, terminated, truncated, _ = reference.step(agent(obs.astype(np.float32)))
            score, length, done = score + reward, length + 1, terminated or truncated
        assert (episode.score, episode.length) == (pytest.approx(score), length)
        assert episode.fps == pytest.approx(1 / reference.unwrapped.dt)  # 125, 125 and 20
        assert 1 <= length <= 1000
    if episodes == 2:
        assert played[0].score != played[1].score  # the seeds start different episodes
    if env == "halfcheetah":
        assert played[0].length == 1000  # never terminates: the time limit ends it


@pytest.mark.parametrize("game, fire", [("pong", 1), ("freeway", None)])
def test_an_ale_game_plays_natively_with_its_own_action_set(tmp_path, game, fire):
    from jaxrl_hb.envs.atari import minimal_actions

    agent = _fresh_policy(tmp_path, algo="dqn", env=game)
    env = native.make_native(game)
    assert list(env.unwrapped.get_action_meanings()) == list(minimal_actions(game))
    assert agent.spec.num_actions == len(minimal_actions(game))
    # 40 agent steps of a game are enough to see how it starts (gymnasium's TimeLimit).
    env = Recorder(gym.wrappers.TimeLimit(env, max_episode_steps=40))
    episode = native.play_episode(agent, env, seed=0, epsilon=0.0, film=False)
    if fire is not None:  # FIRE at the start, not counted as an agent step
        assert env.actions[0] == fire and episode.length == len(env.actions) - 1 == 39
    else:  # no FIRE to press: every step is the agent's
        assert episode.length == len(env.actions) == 40


def test_breakout_native_play_serves_each_ball_and_plays_whole_games(tmp_path):
    breakout = _fresh_policy(tmp_path, algo="dqn", env="breakout")
    assert breakout.config.fire_on_life_loss and breakout.spec.num_actions == 4
    env = Recorder(native.make_native("breakout"))
    obs, _ = env.reset(seed=0)
    assert obs.shape == (4, 84, 84) and obs.dtype == np.uint8
    episode = native.play_episode(breakout, env, seed=0, epsilon=0.0, film=False)
    # FIRE (1) first, then after every lost life while the game goes on.
    assert env.actions[0] == 1
    lost = [i for i in range(1, len(env.lives)) if env.lives[i] < env.lives[i - 1]]
    assert len(lost) == 5 and env.lives[-1] == 0  # the whole 5-life game
    for i in lost[:-1]:
        assert env.actions[i + 1] == 1
    assert episode.length == len(env.actions) - 1  # the reset's FIRE is no agent step
    assert episode.score >= 0 and episode.length < 27_000


def test_the_native_cli_writes_returns_and_a_video(tmp_path, capsys):
    _fresh_policy(tmp_path, algo="ddpg", env="hopper")
    code = evaluate.main([str(tmp_path / "pol"), "--native", "--episodes", "2", "--seed", "3"])
    assert code == 0, capsys.readouterr().err
    result = json.loads((tmp_path / "pol" / "native" / "eval.json").read_text())
    assert result["native"] and result["env"] == "hopper" and len(result["returns"]) == 2
    assert result["return_mean"] == pytest.approx(np.mean(result["returns"]))
    assert result["video"] == "episode0.mp4"  # relative to eval.json's folder
    assert (tmp_path / "pol" / "native" / "episode0.mp4").stat().st_size > 0
    assert "episode 1: return" in capsys.readouterr().out


def test_a_probe_policy_has_no_native_env(tmp_path, capsys):
    probe = _fresh_policy(tmp_path, algo="ddpg", env="probe")
    with pytest.raises(ConfigError, match="has no native gymnasium counterpart"):
        native.evaluate_native(probe, episodes=1)
    assert evaluate.main([str(tmp_path / "pol"), "--native"]) == 2
    assert "env='probe' has no native gymnasium counterpart" in capsys.readouterr().err
    assert native.native_of("brax:ant") is None and native.native_of("pong") == "pong"
