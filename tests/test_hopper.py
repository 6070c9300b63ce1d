"""MJX Hopper against gymnasium's Hopper-v5 (native MuJoCo, float64) step by step."""

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxrl_hb.envs.hopper import PHYSICS, HopperMJX, is_healthy, observation

STEPS = 150  # the reference episode below lasts 340 steps, so all 150 are in contact play
# float32 MJX vs float64 MuJoCo over 150 steps: both settings measured 1.4e-5 (obs) and
# 1.5e-6 (reward); the bounds leave room for other CPUs' float rounding.
OBS_TOL = {"v5": 1e-4, "rk4-4iter": 1e-4}
REWARD_TOL = 1e-4


def _reference_rollout(steps):
    """States, obs, rewards and terminations of gymnasium Hopper-v5 under small random actions."""
    env = gym.make("Hopper-v5")
    env.reset(seed=0)
    data = env.unwrapped.data
    qpos0, qvel0 = data.qpos.copy(), data.qvel.copy()
    rng = np.random.default_rng(0)
    actions, obs, rewards, terms = [], [], [], []
    for _ in range(steps):
        action = 0.1 * rng.uniform(-1, 1, 3)
        o, r, term, trunc, _ = env.step(action)
        actions.append(action)
        obs.append(o)
        rewards.append(r)
        terms.append(term)
        assert not term and not trunc
    return qpos0, qvel0, np.array(actions, np.float32), np.array(obs), np.array(rewards)


@pytest.fixture(scope="module")
def reference():
    return _reference_rollout(STEPS)


@pytest.mark.parametrize("physics", ["v5", "rk4-4iter"])
def test_matches_gymnasium_hopper_v5(reference, physics):
    qpos0, qvel0, actions, ref_obs, ref_rewards = reference
    env = HopperMJX(num_envs=1, physics=physics)
    state = env.reset_from(
        jnp.asarray(qpos0, jnp.float32)[None],
        jnp.asarray(qvel0, jnp.float32)[None],
        jax.random.key(0),
    )
    np.testing.assert_allclose(state.obs[0], observation(qpos0, qvel0), atol=1e-6)

    def rollout(state, actions):
        def body(s, a):
            s = env.step(s, a[None])
            return s, (s.final_obs[0], s.reward[0], s.terminated[0])

        return jax.lax.scan(body, state, actions)

    _, (obs, rewards, terms) = jax.jit(rollout)(state, jnp.asarray(actions))
    obs_err = np.abs(np.asarray(obs) - ref_obs).max()
    reward_err = np.abs(np.asarray(rewards) - ref_rewards).max()
    print(f"{physics}: max |obs err| {obs_err:.2e}, max |reward err| {reward_err:.2e}")
    assert obs_err < OBS_TOL[physics], f"max |obs error| {obs_err:.2e} over {STEPS} steps"
    assert reward_err < REWARD_TOL, f"max |reward error| {reward_err:.2e}"
    assert not np.any(np.asarray(terms))


def test_termination_and_healthy_ranges_follow_v5():
    qpos = np.array([0.0, 1.25, 0.0, 0.0, 0.0, 0.0])
    qvel = np.zeros(6)
    assert bool(is_healthy(qpos, qvel))
    assert not bool(is_healthy(qpos * 0 + np.array([0, 0.69, 0, 0, 0, 0]), qvel))  # too low
    assert not bool(is_healthy(qpos + np.array([0, 0, 0.21, 0, 0, 0]), qvel))  # torso tilted
    assert not bool(is_healthy(qpos, qvel + np.array([0, 0, 0, 0, 0, 101.0])))  # state range
    # x and z velocities are outside the checked state (v5 skips qpos[0:2] only):
    assert not bool(is_healthy(qpos, qvel + np.array([101.0, 0, 0, 0, 0, 0])))


@pytest.fixture(scope="module")
def four_envs():
    """Four euler-4iter envs and their jitted step, compiled once for the tests below."""
    env = HopperMJX(num_envs=4, physics="euler-4iter")
    return env, jax.jit(env.step)


def test_auto_reset_gives_fresh_random_starts_and_keeps_final_obs(four_envs):
    env, step = four_envs
    state = env.reset(jax.random.key(3))
    starts = np.asarray(state.obs)
    assert len({tuple(row) for row in starts.round(7)}) == 4  # every env has its own noise
    assert np.abs(starts - np.asarray(observation(env.init_qpos, jnp.zeros(6)))).max() <= 5e-3

    action = jnp.ones((4, 3))  # full torque: falls within a few dozen steps
    seen_resets = []
    for _ in range(80):
        prev_len = np.asarray(state.episode_length)
        state = step(state, action)
        done = np.asarray(state.terminated | state.truncated)
        if done.any():
            # the stored final obs is the fallen state, the new obs a fresh start near init
            fallen = np.asarray(state.final_obs)[done]
            fresh = np.asarray(state.obs)[done]
            init_obs = np.asarray(observation(env.init_qpos, jnp.zeros(6)))
            assert np.abs(fresh - init_obs).max() <= 5e-3
            assert not np.allclose(fallen, fresh)
            finished = np.asarray(state.finished_length)[done]
            np.testing.assert_array_equal(finished, prev_len[done] + 1)
            assert np.all(np.asarray(state.episode_length)[done] == 0)
            seen_resets.extend(fresh.tolist())
    assert len(seen_resets) >= 4
    assert len({tuple(np.round(r, 7)) for r in seen_resets}) == len(seen_resets)


def test_truncation_at_1000_steps_is_not_termination(four_envs):
    env, step = four_envs
    state = env.reset(jax.random.key(0))
    # Env 0 is at its 1000th step; the others are not, and none falls in one still step.
    state = state.replace(episode_length=jnp.array([999, 5, 5, 5], jnp.int32))
    state = step(state, jnp.zeros((4, 3)))
    np.testing.assert_array_equal(state.truncated, [True, False, False, False])
    assert not np.asarray(state.terminated).any()
    assert int(state.finished_length[0]) == 1000


def test_unknown_physics_is_refused():
    with pytest.raises(ValueError, match="physics='rk2'"):
        HopperMJX(num_envs=1, physics="rk2")
    assert set(PHYSICS) == {"v5", "rk4-4iter", "euler-4iter"}
