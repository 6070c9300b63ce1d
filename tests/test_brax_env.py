"""The brax adapter (`envs/brax_adapter.BraxEnv`) on brax's inverted pendulum (the
cheapest brax env to compile): brax's termination kept apart from the time limit,
auto-reset to a fresh start, and the episode statistics. One jitted step, shared."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

pytest.importorskip("brax")

from jaxrl_hb.envs.brax_adapter import BraxEnv, shapes  # noqa: E402

NAME = "inverted_pendulum"  # obs [cart x, pole angle, their velocities]; +1 per step
ANGLE = 1  # the pole angle's obs index: brax ends the episode past |angle| 0.2


@pytest.fixture(scope="module")
def three_envs():
    env = BraxEnv(name=NAME, num_envs=3)
    return env, jax.jit(env.reset), jax.jit(env.step)


def test_an_env_first_made_inside_a_trace_caches_arrays_not_tracers():
    """The memory check makes the env under eval_shape: the process's one cached brax
    env must still be usable eagerly afterwards."""
    from jaxrl_hb.envs.brax_adapter import raw_env

    raw_env.cache_clear()
    state = jax.eval_shape(lambda: BraxEnv(name=NAME, num_envs=2).reset(jax.random.key(0)))
    assert state.obs.shape == (2, 4)
    env = BraxEnv(name=NAME, num_envs=2)
    assert env.brax_env is raw_env(NAME) and isinstance(env.dt, float) and env.dt > 0
    leaves = jax.tree.leaves(env.brax_env.sys)
    assert leaves and not any(isinstance(x, jax.core.Tracer) for x in leaves)


def test_the_shapes_are_braxs(three_envs):
    env, reset, _ = three_envs
    assert (env.obs_dim, env.action_dim) == tuple(shapes(NAME)) == (4, 1)
    state = reset(jax.random.key(0))
    assert state.obs.shape == (3, 4) and not np.asarray(state.terminated).any()
    # brax's reset: every env from its own key, within brax's +-0.01 of upright
    starts = np.asarray(state.obs)
    assert len({tuple(row) for row in starts.round(7)}) == 3 and np.abs(starts).max() <= 0.01


def test_a_fall_terminates_and_restarts_while_the_time_limit_truncates(three_envs):
    env, reset, step = three_envs
    state = reset(jax.random.key(1))
    # Env 0 is at its 1000th step; envs 1 and 2 push the cart one way until the pole falls.
    state = state.replace(episode_length=jnp.array([999, 0, 0], jnp.int32))
    state = step(state, jnp.array([[0.0], [1.0], [1.0]]))
    np.testing.assert_array_equal(state.truncated, [True, False, False])
    assert not np.asarray(state.terminated).any() and int(state.finished_length[0]) == 1000
    assert float(state.finished_return[0]) == 1.0  # the running return began at the replace
    assert int(state.episode_length[0]) == 0 and np.abs(np.asarray(state.obs[0])).max() <= 0.01
    steps = 1
    while not np.asarray(state.terminated)[1] and steps < 200:
        state = step(state, jnp.array([[0.0], [1.0], [1.0]]))
        steps += 1
    fallen = np.asarray(state.final_obs[1])
    assert abs(fallen[ANGLE]) > 0.2 and not bool(state.truncated[1])
    # brax scores 1 per step, the falling one included: the return is the length
    assert int(state.finished_length[1]) == steps == float(state.finished_return[1])
    assert int(state.episode_length[1]) == 0 and np.abs(np.asarray(state.obs[1])).max() <= 0.01
    # the brax state itself restarted (its pipeline state too), not only the obs
    qpos = np.asarray(state.physics.pipeline_state.qpos[1])
    assert np.abs(qpos).max() <= 0.01


def test_its_states_render_from_braxs_model(three_envs):
    from jaxrl_hb.envs.brax_adapter import render_trace

    env, reset, _ = three_envs
    qpos = np.asarray(reset(jax.random.key(2)).physics.pipeline_state.qpos)  # [3, nq]
    frames, fps = render_trace(env, qpos, 3)
    assert frames.shape[1:] == (240, 320, 3) and frames.std() > 10
    assert fps == pytest.approx(1 / (env.dt * round(1 / (env.dt * 30))))
