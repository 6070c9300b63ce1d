"""Episode videos: MP4 files from RGB frames, and Hopper frames from the MuJoCo renderer.

Breakout's RGB frames come from `envs.atari.BreakoutRGBTwin`; Hopper's are rendered here
from the qpos trajectory of an MJX rollout (MJX has no renderer, so each state is copied
into a native `MjData` and drawn with `mujoco.Renderer`, which needs `MUJOCO_GL=egl` on a
machine without a display).
"""

import os
from typing import NamedTuple

import numpy as np

VIDEO_SIZE = (240, 320)  # (height, width) of rendered Hopper frames
HOPPER_FRAME_STRIDE = 4  # render every 4th env step: 125 Hz physics -> ~31 fps real time


class EpisodeVideo(NamedTuple):
    frames: np.ndarray  # uint8 [T, H, W, 3] RGB
    fps: float  # frames per second of real game/physics time
    score: float  # the episode's return (unclipped game score for Breakout)
    length: int  # agent steps in the episode


def write_mp4(frames: np.ndarray, path: str, fps: float) -> str:
    """Write uint8 RGB frames [T, H, W, 3] as an MP4 (mp4v codec, bundled with OpenCV)."""
    import cv2

    frames = np.asarray(frames)
    if frames.ndim != 4 or frames.shape[-1] != 3 or len(frames) == 0:
        raise ValueError(f"frames must be a non-empty [T, H, W, 3] array, got {frames.shape}")
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    height, width = frames.shape[1:3]
    tmp = path + ".tmp.mp4"
    writer = cv2.VideoWriter(tmp, cv2.VideoWriter_fourcc(*"mp4v"), float(fps), (width, height))
    if not writer.isOpened():
        raise RuntimeError(f"OpenCV cannot write an MP4 at {path}")
    for frame in frames:
        writer.write(cv2.cvtColor(frame, cv2.COLOR_RGB2BGR))  # OpenCV wants BGR
    writer.release()
    os.replace(tmp, path)  # a reader never sees half a video
    return path


def read_mp4(path: str) -> np.ndarray:
    """All frames of an MP4 as uint8 RGB [T, H, W, 3] (for tests and notebooks)."""
    import cv2

    capture = cv2.VideoCapture(path)
    frames = []
    while True:
        ok, frame = capture.read()
        if not ok:
            break
        frames.append(cv2.cvtColor(frame, cv2.COLOR_BGR2RGB))
    capture.release()
    return np.stack(frames) if frames else np.zeros((0, 0, 0, 3), np.uint8)


def render_hopper(mj_model, qpos: np.ndarray, size: tuple = VIDEO_SIZE) -> np.ndarray:
    """Render Hopper states qpos [T, nq] to uint8 RGB frames [T, H, W, 3].

    The camera tracks the torso from the side, as gymnasium's Hopper-v5 default view.
    """
    import mujoco  # MUJOCO_GL defaults to egl: set in jaxrl_hb/__init__.py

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
