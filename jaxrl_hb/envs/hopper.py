"""Hopper-v5 as a batched, pure-JAX env on `mujoco.mjx`.

The model is gymnasium's own `hopper.xml` (the Hopper-v5 asset), and observation,
reward, termination, 1000-step truncation and reset noise follow gymnasium's
`Hopper-v5` exactly, so returns are comparable with published Hopper results.
`physics` picks the solver settings: "v5" is the model as shipped; the faster
variants trade a measured amount of divergence for speed (see README).
"""

import contextlib
import dataclasses
import io
import os
from typing import NamedTuple

import chex
import jax
import jax.numpy as jnp
import mujoco
import numpy as np

# mujoco-mjx prints "Failed to import warp" twice when its optional GPU backend (warp) is
# not installed. That is expected here, and a newcomer would read it as an error.
with contextlib.redirect_stdout(io.StringIO()):
    from mujoco import mjx

from jaxrl_hb.envs.base import EnvState, advance_episode_stats, zeros_like_episode_stats


class PhysicsOptions(NamedTuple):
    """MuJoCo solver settings; `None` keeps the value from the XML."""

    integrator: str  # "rk4" (as shipped) or "euler"
    iterations: int | None  # constraint solver iterations (XML default 100)
    ls_iterations: int | None  # line-search iterations (XML default 50)


PHYSICS = {
    "v5": PhysicsOptions("rk4", None, None),
    "rk4-4iter": PhysicsOptions("rk4", 4, 8),
    "euler-4iter": PhysicsOptions("euler", 4, 8),
}

FRAME_SKIP = 4  # Hopper-v5: 4 physics steps of 0.002 s per env step
FORWARD_REWARD_WEIGHT = 1.0
CTRL_COST_WEIGHT = 1e-3
HEALTHY_REWARD = 1.0
HEALTHY_STATE_RANGE = (-100.0, 100.0)
HEALTHY_Z_RANGE = (0.7, float("inf"))
HEALTHY_ANGLE_RANGE = (-0.2, 0.2)
RESET_NOISE_SCALE = 5e-3
MAX_EPISODE_STEPS = 1000
OBS_VELOCITY_CLIP = 10.0
VIDEO_SIZE = (240, 320)  # (height, width) of rendered frames
VIDEO_FRAME_STRIDE = 4  # render every 4th env step: 125 Hz physics -> ~31 fps real time


def hopper_xml_path() -> str:
    """Path of gymnasium's Hopper-v5 model file (shipped inside the gymnasium wheel)."""
    import gymnasium.envs.mujoco as gym_mujoco

    return os.path.join(os.path.dirname(gym_mujoco.__file__), "assets", "hopper.xml")


def load_mj_model(physics: str = "v5") -> mujoco.MjModel:
    """The native MuJoCo model with the solver settings of `physics` applied."""
    if physics not in PHYSICS:
        raise ValueError(f"physics={physics!r} is not one of {sorted(PHYSICS)}")
    options = PHYSICS[physics]
    model = mujoco.MjModel.from_xml_path(hopper_xml_path())
    model.opt.integrator = {
        "rk4": mujoco.mjtIntegrator.mjINT_RK4,
        "euler": mujoco.mjtIntegrator.mjINT_EULER,
    }[options.integrator]
    if options.iterations is not None:
        model.opt.iterations = options.iterations
    if options.ls_iterations is not None:
        model.opt.ls_iterations = options.ls_iterations
    return model


def observation(qpos: chex.Array, qvel: chex.Array) -> chex.Array:
    """Hopper-v5 obs: qpos without x, then qvel clipped to +-10. [..., 11]."""
    return jnp.concatenate(
        [qpos[..., 1:], jnp.clip(qvel, -OBS_VELOCITY_CLIP, OBS_VELOCITY_CLIP)], axis=-1
    )


def is_healthy(qpos: chex.Array, qvel: chex.Array) -> chex.Array:
    """Hopper-v5 health: z and torso angle in range, and every state entry but x, z bounded."""
    z, angle = qpos[..., 1], qpos[..., 2]
    state = jnp.concatenate([qpos[..., 2:], qvel], axis=-1)
    healthy_state = jnp.all(
        (state > HEALTHY_STATE_RANGE[0]) & (state < HEALTHY_STATE_RANGE[1]), axis=-1
    )
    healthy_z = (z > HEALTHY_Z_RANGE[0]) & (z < HEALTHY_Z_RANGE[1])
    healthy_angle = (angle > HEALTHY_ANGLE_RANGE[0]) & (angle < HEALTHY_ANGLE_RANGE[1])
    return healthy_state & healthy_z & healthy_angle


def step_reward(x_before, x_after, action, healthy, dt: float) -> chex.Array:
    """Hopper-v5 reward: forward velocity + healthy bonus - 1e-3 * |action|^2. [...]."""
    forward = FORWARD_REWARD_WEIGHT * (x_after - x_before) / dt
    ctrl_cost = CTRL_COST_WEIGHT * jnp.sum(jnp.square(action), axis=-1)
    return forward + HEALTHY_REWARD * healthy.astype(jnp.float32) - ctrl_cost


@dataclasses.dataclass(frozen=True, eq=False)
class HopperMJX:
    """Batched Hopper-v5 on MJX. Static: `num_envs`, `physics`. Methods are pure.

    eq=False keeps hashing by identity, so one env object can be a static jit argument.
    """

    num_envs: int
    physics: str = "v5"
    obs_dim: int = 11
    action_dim: int = 3
    max_episode_steps: int = MAX_EPISODE_STEPS

    def __post_init__(self):
        if self.num_envs < 1:
            raise ValueError(f"num_envs={self.num_envs} must be >= 1")
        mj_model = load_mj_model(self.physics)
        object.__setattr__(self, "mj_model", mj_model)
        # On this process's own device: MJX would pick global device 0, which in a
        # multi-host run only process 0 can address.
        device = jax.local_devices()[0]
        object.__setattr__(self, "mjx_model", mjx.put_model(mj_model, device=device))
        object.__setattr__(self, "dt", float(mj_model.opt.timestep) * FRAME_SKIP)
        object.__setattr__(self, "init_qpos", jnp.asarray(mj_model.qpos0, jnp.float32))
        object.__setattr__(self, "action_low", jnp.asarray(mj_model.actuator_ctrlrange[:, 0]))
        object.__setattr__(self, "action_high", jnp.asarray(mj_model.actuator_ctrlrange[:, 1]))

    # -- physics of one env; vmapped below --------------------------------------------
    def _fresh_data(self, qpos: chex.Array, qvel: chex.Array) -> mjx.Data:
        """A zeroed MJX data with the given state, as gymnasium's reset + set_state does."""
        data = mjx.make_data(self.mjx_model)
        return data.replace(qpos=qpos, qvel=qvel)

    def _random_start(self, key: chex.PRNGKey) -> tuple[chex.Array, chex.Array]:
        """Hopper-v5 reset: init state plus uniform noise of +-5e-3 on qpos and qvel."""
        key_pos, key_vel = jax.random.split(key)
        nq, nv = self.mj_model.nq, self.mj_model.nv
        noise = RESET_NOISE_SCALE
        qpos = self.init_qpos + jax.random.uniform(key_pos, (nq,), minval=-noise, maxval=noise)
        qvel = jax.random.uniform(key_vel, (nv,), minval=-noise, maxval=noise)
        return qpos, qvel

    def _physics_step(self, data: mjx.Data, action: chex.Array) -> mjx.Data:
        data = data.replace(ctrl=action)

        def substep(_, d):
            return mjx.step(self.mjx_model, d)

        return jax.lax.fori_loop(0, FRAME_SKIP, substep, data)

    # -- batched protocol ---------------------------------------------------------------
    def reset_from(self, qpos: chex.Array, qvel: chex.Array, key: chex.PRNGKey) -> EnvState:
        """Start every env from a given state ([envs, nq], [envs, nv]); used by tests."""
        data = jax.vmap(self._fresh_data)(qpos, qvel)
        obs = observation(qpos, qvel)
        return EnvState(
            physics=data,
            obs=obs,
            final_obs=obs,
            key=key,
            **zeros_like_episode_stats(self.num_envs),
        )

    def reset(self, key: chex.PRNGKey) -> EnvState:
        key, reset_key = jax.random.split(key)
        qpos, qvel = jax.vmap(self._random_start)(jax.random.split(reset_key, self.num_envs))
        return self.reset_from(qpos, qvel, key)

    def step(self, state: EnvState, action: chex.Array) -> EnvState:
        """Advance every env one Hopper-v5 step (4 substeps); auto-reset finished ones.

        action: [envs, 3] in [-1, 1] (clipped by MuJoCo's ctrlrange anyway).
        """
        data = state.physics
        x_before = data.qpos[:, 0]
        data = jax.vmap(self._physics_step)(data, action)
        healthy = is_healthy(data.qpos, data.qvel)
        reward = step_reward(x_before, data.qpos[:, 0], action, healthy, self.dt)
        next_obs = observation(data.qpos, data.qvel)
        stats, done = advance_episode_stats(state, reward, ~healthy, self.max_episode_steps)

        # Every episode gets its own fresh random start (never one cached state).
        key, reset_key = jax.random.split(state.key)
        start_qpos, start_qvel = jax.vmap(self._random_start)(
            jax.random.split(reset_key, self.num_envs)
        )
        fresh = jax.vmap(self._fresh_data)(start_qpos, start_qvel)
        data = jax.tree.map(
            lambda new, old: jnp.where(done.reshape((-1,) + (1,) * (old.ndim - 1)), new, old),
            fresh,
            data,
        )
        obs = jnp.where(done[:, None], observation(start_qpos, start_qvel), next_obs)
        return EnvState(physics=data, obs=obs, final_obs=next_obs, key=key, **stats)


def render(mj_model: mujoco.MjModel, qpos, size: tuple = VIDEO_SIZE):
    """Render Hopper states qpos [T, nq] to uint8 RGB frames [T, H, W, 3].

    MJX has no renderer, so each state is copied into a native `MjData` and drawn with
    `mujoco.Renderer` (`MUJOCO_GL=egl` on a machine without a display). The camera
    tracks the torso from the side, as gymnasium's Hopper-v5 default view.
    """
    data = mujoco.MjData(mj_model)
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_TRACKING
    camera.trackbodyid = 1  # the torso
    camera.distance, camera.elevation, camera.azimuth = 3.0, -20.0, 90.0
    frames = np.zeros((len(qpos),) + tuple(size) + (3,), np.uint8)
    with mujoco.Renderer(mj_model, *size) as renderer:
        for index, state in enumerate(np.asarray(qpos, np.float64)):
            data.qpos[:] = state
            mujoco.mj_forward(mj_model, data)  # the tracking camera needs body centres of mass
            renderer.update_scene(data, camera=camera)
            frames[index] = renderer.render()
    return frames
