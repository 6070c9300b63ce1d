"""Episode videos: MP4 files from RGB frames.

The frames come from each env's own drawing, named by its `envs.registry` entry:
Hopper's from the MuJoCo renderer (`envs.hopper.render`), Breakout's from
`envs.atari.BreakoutRGBTwin`, the probes' from their state.
"""

import os
from typing import NamedTuple

import numpy as np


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
