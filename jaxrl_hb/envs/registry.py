"""The env registry: the only place that lists the envs, by the name `--env` takes.

An entry says what builds the env, its observation and action shapes, and how a greedy
episode of it becomes video frames. Two kinds:

- `JaxEnvEntry`: a pure-JAX `Env` (`base.Env`) stepped inside the jitted scan. A video
  records `trace(env_state)` of every state acted in, then `render` draws the frames.
- `HostEnvEntry`: a numpy `HostEnv` (`base.HostEnv`) behind the ordered host callback. A
  video replays the episode's actions in `make_video`'s twin, which returns RGB frames.

`make(num_envs, settings)` reads the env's own settings from `settings` (a run config:
Hopper its `physics`, Breakout `fire_on_life_loss`). An algorithm lists the envs it
trains (`algos.base.Algorithm.envs`), its default first.
"""

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np

from jaxrl_hb.envs import atari, hopper, probe

# The pixel probe's games: a life lost every 5 steps, the game over after 20 (4 lives).
PIXEL_PROBE_GAME = dict(game_length=20, life_every=5)
# The continuous probe's reward: 1 - PROBE_PENALTY * |a - target|^2 (one best action).
PROBE_PENALTY = 1.0


@dataclasses.dataclass(frozen=True)
class JaxEnvEntry:
    name: str
    description: str
    make: Callable  # (num_envs, settings) -> Env
    obs_dim: int
    action_dim: int
    trace: Callable  # (EnvState) -> pytree a video needs of the state each action met
    render: Callable  # (env, trace of env 0 [T, ...], length) -> (frames [F, H, W, 3], fps)
    kind: str = "jax"


@dataclasses.dataclass(frozen=True)
class HostEnvEntry:
    name: str
    description: str
    make: Callable  # (num_envs, settings) -> HostEnv
    obs_shape: tuple  # one obs, without the env axis
    obs_dtype: Any
    num_actions: int
    host_nbytes: Callable  # (games) -> host bytes of that many games
    make_video: Callable  # (num_envs, settings) -> twin: reset(seeds), step(actions), close()
    video_fps: float  # frames per second of one agent step per frame
    kind: str = "host"


def render_hopper_trace(env, qpos, length: int):
    """Frames of every `VIDEO_FRAME_STRIDE`-th state of a Hopper episode (qpos [T, nq])."""
    stride = hopper.VIDEO_FRAME_STRIDE
    frames = hopper.render(env.mj_model, np.asarray(qpos)[:length][::stride])
    return frames, 1.0 / (env.dt * stride)


def render_probe_trace(env, last_actions, length: int):
    """One frame per state of a probe episode: the action that led to it against the
    target (last_actions [T, action_dim]; the first state's is zero, nothing taken yet)."""
    frames = probe.render_probe_actions(np.asarray(last_actions)[:length], env.target)
    return frames, probe.PROBE_FPS


ENVS: dict[str, JaxEnvEntry | HostEnvEntry] = {
    "hopper": JaxEnvEntry(
        name="hopper",
        description="Hopper-v5 on MuJoCo MJX",
        make=lambda num_envs, settings: hopper.HopperMJX(
            num_envs=num_envs, physics=settings.physics
        ),
        obs_dim=hopper.HopperMJX.obs_dim,
        action_dim=hopper.HopperMJX.action_dim,
        trace=lambda state: state.physics.qpos,
        render=render_hopper_trace,
    ),
    "probe": JaxEnvEntry(
        name="probe",
        description="a constant-reward probe with one best action (compiles in seconds)",
        make=lambda num_envs, settings: probe.ConstantRewardProbe(
            num_envs=num_envs, penalty=PROBE_PENALTY
        ),
        obs_dim=probe.ConstantRewardProbe.obs_dim,
        action_dim=probe.ConstantRewardProbe.action_dim,
        trace=lambda state: state.physics,
        render=render_probe_trace,
    ),
    "breakout": HostEnvEntry(
        name="breakout",
        description="ALE Breakout (84x84 greyscale, 4-frame stacks)",
        make=lambda num_envs, settings: atari.BreakoutHost(
            num_envs, num_threads=0, fire_on_life_loss=settings.fire_on_life_loss
        ),
        obs_shape=atari.BreakoutHost.obs_shape,
        obs_dtype=atari.BreakoutHost.obs_dtype,
        num_actions=atari.BreakoutHost.num_actions,
        host_nbytes=lambda games: atari.ALE_BASE_BYTES + atari.ALE_BYTES_PER_ENV * games,
        make_video=lambda num_envs, settings: atari.BreakoutRGBTwin(
            num_envs, fire_on_life_loss=settings.fire_on_life_loss
        ),
        video_fps=15.0,  # one frame per agent step (4 emulator frames of 1/60 s): real time
    ),
    "pixel-probe": HostEnvEntry(
        name="pixel-probe",
        description="deterministic 84x84 frame stacks without ALE (atari.CountingHost)",
        make=lambda num_envs, settings: atari.CountingHost(num_envs, **PIXEL_PROBE_GAME),
        obs_shape=atari.CountingHost.obs_shape,
        obs_dtype=atari.CountingHost.obs_dtype,
        num_actions=atari.CountingHost.num_actions,
        # The host keeps each env's stack of frames, nothing else of size.
        host_nbytes=lambda games: games * int(np.prod(atari.CountingHost.obs_shape)),
        make_video=lambda num_envs, settings: atari.CountingRGBTwin(num_envs, **PIXEL_PROBE_GAME),
        video_fps=15.0,
    ),
}
