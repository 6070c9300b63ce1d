"""A policy played in gymnasium's own envs, not the ones it trained in: `Hopper-v5` on
native MuJoCo, and `ALE/Breakout-v5` preprocessed as training saw it.

Breakout as training plays it (`envs/atari.BreakoutHost`): frame skip 4 with the last two
frames max-pooled, 84x84 greyscale, 4-frame stacks, up to 30 no-ops and FIRE at reset,
no sticky actions, full 5-life games capped at 108,000 frames, FIRE on the step after a
lost life when the policy was trained so, and the run's evaluation epsilon.
"""

import dataclasses

import numpy as np

from jaxrl_hb.core.errors import ConfigError

BREAKOUT_MAX_FRAMES = 108_000  # 27,000 agent steps, as training's evaluation games
FIRE_MEANING = "FIRE"


@dataclasses.dataclass(frozen=True)
class NativeEpisode:
    score: float  # the undiscounted, unclipped return
    length: int  # agent steps
    frames: np.ndarray | None = None  # [T, H, W, 3] uint8 when filmed
    fps: float = 0.0


def make_hopper(render: bool = False):
    import gymnasium as gym

    return gym.make("Hopper-v5", render_mode="rgb_array" if render else None)


def make_breakout(render: bool = False):
    import ale_py
    import gymnasium as gym
    from gymnasium.wrappers import AtariPreprocessing, FrameStackObservation

    gym.register_envs(ale_py)
    env = gym.make(
        "ALE/Breakout-v5",
        frameskip=1,  # AtariPreprocessing skips (and max-pools) as training does
        repeat_action_probability=0.0,
        max_num_frames_per_episode=BREAKOUT_MAX_FRAMES,
        render_mode="rgb_array" if render else None,
    )
    env = AtariPreprocessing(
        env, noop_max=30, frame_skip=4, screen_size=84, grayscale_obs=True,
        terminal_on_life_loss=False,
    )  # fmt: skip
    return FrameStackObservation(env, 4)


# The env a policy trained on -> (the gymnasium env that plays it natively, the frames
# per second of one rendered frame per agent step: Hopper's dt 0.008 s, Breakout's 4
# emulator frames of 1/60 s).
NATIVE = {"hopper": (make_hopper, 125.0), "breakout": (make_breakout, 15.0)}


def check_native(env: str) -> None:
    if env not in NATIVE:
        raise ConfigError(
            f"env={env!r} has no native gymnasium counterpart to play in: --native takes "
            f"a policy of {sorted(NATIVE)}"
        )


def play_episode(policy, env, seed: int, epsilon: float, film: bool) -> NativeEpisode:
    """One full episode of `policy` (a `launch.policy.Policy`) in `env`, seeded."""
    rng = np.random.default_rng(seed)
    obs, info = env.reset(seed=seed)
    meanings = _action_meanings(env)
    fire = meanings.index(FIRE_MEANING) if FIRE_MEANING in meanings else None
    fire_on_life_loss = fire is not None and getattr(policy.config, "fire_on_life_loss", False)
    if fire is not None:  # a new game is served by FIRE, as training's reset does
        obs, _, _, _, info = env.step(fire)
    lives = info.get("lives")
    score, length, frames, fire_due = 0.0, 0, [], False
    while True:
        if film:
            frames.append(env.render())
        action = policy(np.asarray(obs))
        if policy.spec.num_actions is not None:
            if rng.random() < epsilon:
                action = rng.integers(policy.spec.num_actions)
            action = fire if fire_due else int(action)
        obs, reward, terminated, truncated, info = env.step(action)
        score += float(reward)
        length += 1
        if terminated or truncated:
            break
        fire_due = fire_on_life_loss and info.get("lives", lives) < lives
        lives = info.get("lives", lives)
    return NativeEpisode(score, length, np.stack(frames) if film else None)


def make_native(env: str, render: bool = False):
    """The gymnasium env that plays a policy trained on `env` (one-line error if none)."""
    check_native(env)
    return NATIVE[env][0](render)


def _action_meanings(env) -> list[str]:
    unwrapped = env.unwrapped
    return (
        list(unwrapped.get_action_meanings()) if hasattr(unwrapped, "get_action_meanings") else []
    )


def evaluate_native(policy, episodes: int, seed: int = 0, film_first: bool = False):
    """[NativeEpisode] of `episodes` episodes seeded seed, seed+1, ...; the first filmed
    if asked. Epsilon: the policy's evaluation epsilon (DQN's `eval_epsilon`), else 0."""
    check_native(policy.spec.env)
    epsilon = float(getattr(policy.config, "eval_epsilon", 0.0))
    results = []
    for index in range(episodes):
        film = film_first and index == 0
        env = make_native(policy.spec.env, render=film)
        try:
            episode = play_episode(policy, env, seed + index, epsilon, film)
        finally:
            env.close()
        results.append(dataclasses.replace(episode, fps=NATIVE[policy.spec.env][1]))
    return results
