"""Breakout host env: FIRE after a life is lost, in the host and its RGB video twin."""

import numpy as np

from jaxrl_hb.envs.atari import FIRE, BreakoutHost, BreakoutRGBTwin, LifeLossFire

NOOP = 0


def play_noop(host, steps: int):
    """Lives lost and games ended while only NOOP is chosen, over `steps` agent steps."""
    host.reset(np.array([3]))
    lives_lost = games = 0
    for _ in range(steps):
        out = host.step(np.array([NOOP]))
        lives_lost += int(out.terminated[0] and not out.game_over[0])
        games += int(out.game_over[0])
    host.close()
    return lives_lost, games


def test_a_noop_policy_loses_every_life_only_when_fire_is_pressed_for_it():
    # The game start serves the first ball by itself; after that the ball comes back only
    # on FIRE. With the rule a NOOP player loses its 5 lives quickly (a game ends);
    # without it the game idles after the first life.
    lives_lost, games = play_noop(BreakoutHost(1, fire_on_life_loss=True), 1500)
    assert games >= 1 and lives_lost >= 4
    lives_lost, games = play_noop(BreakoutHost(1, fire_on_life_loss=False), 1500)
    assert (lives_lost, games) == (1, 0)


def test_fire_replaces_only_the_step_after_a_life_loss():
    rule = LifeLossFire(3, enabled=True)
    np.testing.assert_array_equal(rule.actions([2, 3, 0]), [2, 3, 0])
    rule.observe(np.array([False, True, False]))
    np.testing.assert_array_equal(rule.actions([2, 3, 0]), [2, FIRE, 0])
    rule.observe(np.zeros(3, bool))
    np.testing.assert_array_equal(rule.actions([2, 3, 0]), [2, 3, 0])
    off = LifeLossFire(3, enabled=False)
    off.observe(np.ones(3, bool))
    np.testing.assert_array_equal(off.actions([2, 3, 0]), [2, 3, 0])


def test_rgb_twin_fires_when_the_host_does():
    # NOOP only: every ball after the first is served by the rule, in both envs alike.
    host, twin = BreakoutHost(1), BreakoutRGBTwin(1)
    host.reset(np.array([5]))
    twin.reset(np.array([5]))
    lives_lost = 0
    for _ in range(1500):
        out = host.step(np.array([NOOP]))
        twin.step(np.array([NOOP]))
        np.testing.assert_array_equal(twin.reward, out.reward)
        if not out.first.any():
            np.testing.assert_array_equal(twin.lives, host._book.lives)
        lives_lost += int(out.terminated[0])
    assert lives_lost >= 5
    host.close()
    twin.close()
