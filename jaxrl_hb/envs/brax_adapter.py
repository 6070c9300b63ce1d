"""Any brax env (`--env brax:<name>`, e.g. `brax:ant`) as a batched `Env` (`base.Env`).

brax's raw env (`brax.envs.get_environment(name, backend="mjx")`, no wrappers) is
vmapped over `num_envs`; this adapter adds what brax's wrappers would, the way every env
here does it: auto-reset with a fresh random start per episode, brax's `done` as
termination kept apart from the 1000-step time limit (truncation, bootstrapped through),
and the episode statistics (`base.advance_episode_stats`). The rewards, observations and
models are brax's own, not gymnasium's: `brax:hopper` is not Hopper-v5 (README).

brax is optional: without it, or for a name brax does not have (or one without an mjx
backend), `raw_env` raises a one-line ConfigError before anything is built.
"""

import contextlib
import dataclasses
import functools
import io
import warnings
from typing import NamedTuple

import chex
import jax
import jax.numpy as jnp
import numpy as np

from jaxrl_hb.core.errors import ConfigError
from jaxrl_hb.envs.base import EnvState, advance_episode_stats, zeros_like_episode_stats

PREFIX = "brax:"
BACKEND = "mjx"
MAX_EPISODE_STEPS = 1000  # brax's own default episode length (`brax.envs.create`)
INSTALL = "pip install -c constraints.txt brax==0.14.2"
VIDEO_FPS = 30.0  # videos render every n-th step so that they play at about this rate


def _brax_envs():
    """brax's env module, or a one-line ConfigError when brax is not installed."""
    try:
        # mjx prints "Failed to import warp"; brax's jaxopt warns that it is unmaintained.
        with contextlib.redirect_stdout(io.StringIO()), warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)
            from brax import envs
    except ImportError:
        raise ConfigError(
            f"--env brax:<name> needs brax, which is not installed: {INSTALL}"
        ) from None
    return envs


def names() -> list[str]:
    """The envs brax registers (what `brax:<name>` takes)."""
    return sorted(_brax_envs()._envs)


@functools.cache
def raw_env(name: str):
    """brax's env `name` on the mjx backend, without wrappers (built once per process)."""
    envs = _brax_envs()
    if name not in envs._envs:
        raise ConfigError(
            f"env={PREFIX + name!r} is invalid: brax has no env {name!r}; brax:<name> takes "
            f"one of {names()}"
        )
    with warnings.catch_warnings():
        # brax warns on every env that its pipelines are no longer maintained (MJX is);
        # the mjx backend used here is MJX itself.
        warnings.simplefilter("ignore", UserWarning)
        try:
            return envs.get_environment(name, backend=BACKEND)
        except ValueError as err:  # e.g. swimmer: "Unsupported backend: mjx."
            raise ConfigError(
                f"env={PREFIX + name!r} is invalid: brax's {name} does not run on its "
                f"{BACKEND} backend ({err})"
            ) from None


class Shapes(NamedTuple):
    obs_dim: int
    action_dim: int


@functools.cache
def shapes(name: str) -> Shapes:
    """Observation and action sizes of brax env `name` (ConfigError if there is none).

    From a traced reset: brax's own `observation_size` runs one reset eagerly, op by op,
    which takes minutes on CPU for Ant."""
    env = raw_env(name)
    # An abstract key (shape and dtype only): no random stream exists, none is reused.
    abstract_key = jax.eval_shape(jax.random.key, 0)
    reset = jax.eval_shape(env.reset, abstract_key)
    return Shapes(int(reset.obs.shape[-1]), int(env.action_size))


@dataclasses.dataclass(frozen=True, eq=False)
class BraxEnv:
    """`num_envs` copies of brax env `name`, batched. Methods are pure; `physics` of the
    `EnvState` is brax's own `State` ([envs] leading axis).

    eq=False keeps hashing by identity, so one env object can be a static jit argument.
    """

    name: str
    num_envs: int
    max_episode_steps: int = MAX_EPISODE_STEPS

    def __post_init__(self):
        if self.num_envs < 1:
            raise ValueError(f"num_envs={self.num_envs} must be >= 1")
        # Eager even when made inside a trace (the memory check builds the env under
        # eval_shape): brax computes dt with jax ops, and the cached env must hold
        # arrays, never a trace's tracers.
        with jax.ensure_compile_time_eval():
            object.__setattr__(self, "brax_env", raw_env(self.name))
            object.__setattr__(self, "dt", float(self.brax_env.dt))
        object.__setattr__(self, "obs_dim", shapes(self.name).obs_dim)
        object.__setattr__(self, "action_dim", shapes(self.name).action_dim)

    def _fresh(self, key: chex.PRNGKey):
        """A brax reset of every env, each from its own key: brax State [envs]."""
        return jax.vmap(self.brax_env.reset)(jax.random.split(key, self.num_envs))

    def _per_env(self, x) -> chex.Array:
        """A brax scalar (some envs return a Python float) as float32 [envs]."""
        return jnp.broadcast_to(jnp.asarray(x, jnp.float32), (self.num_envs,))

    def reset(self, key: chex.PRNGKey) -> EnvState:
        key, reset_key = jax.random.split(key)
        brax_state = self._fresh(reset_key)
        return EnvState(
            physics=brax_state,
            obs=brax_state.obs,
            final_obs=brax_state.obs,
            key=key,
            **zeros_like_episode_stats(self.num_envs),
        )

    def step(self, state: EnvState, action: chex.Array) -> EnvState:
        """One brax step of every env (action [envs, action_dim] in [-1, 1], brax's
        range); finished episodes restart from a fresh brax reset."""
        stepped = jax.vmap(self.brax_env.step)(state.physics, action)
        reward = self._per_env(stepped.reward)
        terminated = self._per_env(stepped.done) > 0.5
        stats, done = advance_episode_stats(state, reward, terminated, self.max_episode_steps)
        key, reset_key = jax.random.split(state.key)
        fresh = self._fresh(reset_key)
        # brax returns some leaves as Python floats, so both sides are cast to the stepped
        # state's arrays before choosing per env.
        stepped = jax.tree.map(jnp.asarray, stepped)
        physics = jax.tree.map(
            lambda new, old: jnp.where(
                done.reshape((-1,) + (1,) * (jnp.ndim(old) - 1)), new, old
            ).astype(old.dtype),
            fresh,
            stepped,
        )
        obs = jnp.where(done[:, None], fresh.obs, stepped.obs)
        return EnvState(physics=physics, obs=obs, final_obs=stepped.obs, key=key, **stats)


def render_trace(env: BraxEnv, qpos, length: int):
    """(frames [F, H, W, 3], fps) of a brax episode (qpos [T, nq] of the states acted in),
    drawn by MuJoCo from brax's model, every n-th state for about VIDEO_FPS."""
    from jaxrl_hb.envs import mujoco_v5

    stride = max(1, int(round(1.0 / (env.dt * VIDEO_FPS))))
    camera = mujoco_v5.Camera(body=1, distance=4.0, elevation=-20.0, azimuth=90.0)
    frames = mujoco_v5.render(
        env.brax_env.sys.mj_model, np.asarray(qpos)[:length][::stride], camera
    )
    return frames, 1.0 / (env.dt * stride)
