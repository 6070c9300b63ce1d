"""Videos: the MP4 writer, Hopper rendering through MuJoCo (EGL), Breakout's RGB twin, and
the probes' frames."""

import cv2
import numpy as np
import pytest

from jaxrl_hb.envs.atari import BreakoutHost, BreakoutRGBTwin, CountingHost, CountingRGBTwin
from jaxrl_hb.envs.hopper import load_mj_model
from jaxrl_hb.envs.hopper import render as render_hopper
from jaxrl_hb.envs.probe import render_probe_actions
from jaxrl_hb.store.video import read_mp4, write_mp4


def test_mp4_round_trip_keeps_frames_and_fps(tmp_path):
    # Smooth gradients that move: a lossy codec keeps them close.
    y, x = np.mgrid[0:64, 0:96]
    frames = np.stack(
        [np.stack([(x + 4 * t) % 256, y * 4, np.full_like(x, 128)], -1) for t in range(20)]
    ).astype(np.uint8)
    path = write_mp4(frames, str(tmp_path / "v" / "clip.mp4"), fps=25)
    back = read_mp4(path)
    assert back.shape == frames.shape
    assert np.abs(back.astype(int) - frames.astype(int)).mean() < 6
    capture = cv2.VideoCapture(path)
    assert capture.get(cv2.CAP_PROP_FPS) == pytest.approx(25)
    assert not (tmp_path / "v" / "clip.mp4.tmp.mp4").exists()


@pytest.mark.parametrize("shape", [(0, 8, 8, 3), (4, 8, 8), (4, 8, 8, 4)])
def test_mp4_rejects_bad_frames(tmp_path, shape):
    with pytest.raises(ValueError, match="frames must be"):
        write_mp4(np.zeros(shape, np.uint8), str(tmp_path / "bad.mp4"), fps=10)


def test_hopper_render_follows_the_state():
    model = load_mj_model("v5")
    standing = np.asarray(model.qpos0, np.float64)
    fallen = standing.copy()
    fallen[1] -= 0.9  # torso down near the floor
    fallen[2] = 1.2  # and tilted
    frames = render_hopper(model, np.stack([standing, standing, fallen]), size=(96, 128))
    assert frames.shape == (3, 96, 128, 3) and frames.dtype == np.uint8
    assert frames[0].std() > 10  # a lit scene, not a blank buffer
    np.testing.assert_array_equal(frames[0], frames[1])  # same state, same picture
    assert np.abs(frames[0].astype(int) - frames[2].astype(int)).mean() > 2


def test_rgb_twin_plays_the_same_game_as_the_host():
    # Rewards and lives at every step identify the game: a twin seeded differently
    # disagrees within a few hundred random steps (checked by hand: 7 reward mismatches).
    seeds = np.array([11, 12])
    host, twin = BreakoutHost(2), BreakoutRGBTwin(2)
    host.reset(seeds)
    rgb = twin.reset(seeds)
    assert rgb.shape == (2, 210, 160, 3) and rgb.std() > 10
    rng = np.random.default_rng(0)
    lives_lost, points = 0, 0.0
    for _ in range(400):
        actions = rng.integers(0, 4, size=2)
        out, rgb = host.step(actions), twin.step(actions)
        np.testing.assert_array_equal(twin.reward, out.reward)
        if not out.first.any():
            np.testing.assert_array_equal(twin.lives, host._book.lives)
        lives_lost += int(out.terminated.sum())
        points += float(out.reward.sum())
    assert lives_lost > 0 and points > 0  # the check covered scoring and life losses
    host.close()
    twin.close()


def test_probe_frames_draw_the_action_against_the_target():
    # actions -1, 0.5 (the target) and 1 in a 96-pixel band over [-1, 1]: columns 0, 71, 95.
    frames = render_probe_actions(np.array([[-1.0], [0.5], [1.0]]), target=0.5)
    assert frames.shape == (3, 16, 96, 3) and frames.dtype == np.uint8
    row = 8  # inside the band
    assert frames[0, row, 0].tolist() == [255, 24, 24]  # the action, red on dark grey
    assert frames[0, row, 71].tolist() == [24, 255, 24]  # the target, green
    assert frames[1, row, 71].tolist() == [255, 255, 24]  # on target: red and green meet
    assert frames[2, row, 95].tolist() == [255, 24, 24]
    assert frames[2, row, 50].tolist() == [24, 24, 24]  # nothing drawn elsewhere
    assert (frames[:, 0] == 24).all()  # the band's edge rows stay background
    two_dims = render_probe_actions(np.array([[0.5, -1.0]]), target=0.5)
    assert two_dims.shape == (1, 32, 96, 3) and two_dims[0, 24, 0, 0] == 255


def test_counting_rgb_twin_plays_the_same_game_as_its_host():
    seeds = np.array([3, 40])
    host, twin = (
        CountingHost(2, game_length=5, life_every=2),
        CountingRGBTwin(2, game_length=5, life_every=2),
    )
    obs, rgb = host.reset(seeds), twin.reset(seeds)
    for step in range(12):
        assert rgb.shape == (2, 84, 84, 3)
        np.testing.assert_array_equal(rgb, np.repeat(obs[:, -1, :, :, None], 3, -1))
        actions = np.array([step % 4, (step + 1) % 4])
        obs, rgb = host.step(actions).obs, twin.step(actions)
