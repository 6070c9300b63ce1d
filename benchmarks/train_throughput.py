"""Training throughput: our jitted loop (MJX Hopper, device replay, updates inside
lax.scan) against a CleanRL-style baseline written here (gymnasium Hopper-v5 stepped from
Python, numpy replay, the same jitted DDPG update, the same networks, batch and update
ratio), env steps/s side by side in one run, medians of several repeats.

    python benchmarks/train_throughput.py [--presets default paper] [--repeats 3]
"""

import argparse
import os
import sys

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from jaxrl_hb.algos.ddpg.recipe import build  # noqa: E402
from jaxrl_hb.config import from_preset, to_hparams, validate  # noqa: E402
from jaxrl_hb.types import Transition  # noqa: E402

from common import hardware, median_rate, write_result  # noqa: E402


def baseline_rate(config, steps: int, repeats: int, seed: int = 0):
    """CleanRL-style DDPG: one native env, Python loop, numpy ring buffer, jitted update."""
    agent = build(config).agent  # same networks and update as ours
    hparams = to_hparams(config)
    env = gym.make("Hopper-v5")
    obs, _ = env.reset(seed=seed)
    cap, batch = config.memory_size, config.batch_size
    store = {
        "obs": np.zeros((cap, 11), np.float32),
        "action": np.zeros((cap, 3), np.float32),
        "reward": np.zeros(cap, np.float32),
        "next_obs": np.zeros((cap, 11), np.float32),
        "terminated": np.zeros(cap, bool),
    }
    act = jax.jit(agent.act)
    update = jax.jit(agent.update)
    rng = np.random.default_rng(seed)
    key, update_base_key = jax.random.split(jax.random.key(seed))
    state = {"agent": agent.init(key, hparams), "obs": obs, "pos": 0, "size": 0, "step": 0}

    def one_step():
        s = state
        action_key = jax.random.fold_in(key, s["step"])
        action = np.asarray(
            act(s["agent"], jnp.asarray(s["obs"])[None], action_key, hparams, s["step"])
        )[0]
        next_obs, reward, term, trunc, _ = env.step(action)
        i = s["pos"]
        store["obs"][i], store["action"][i], store["reward"][i] = s["obs"], action, reward
        store["next_obs"][i], store["terminated"][i] = next_obs, term
        s["pos"], s["size"] = (i + 1) % cap, min(s["size"] + 1, cap)
        s["obs"] = env.reset()[0] if (term or trunc) else next_obs
        s["step"] += 1
        if s["size"] >= batch:
            idx = rng.integers(0, s["size"], batch)
            sample = Transition(**{k: jnp.asarray(v[idx]) for k, v in store.items()})
            update_key = jax.random.fold_in(update_base_key, s["step"])
            s["agent"], metrics = update(s["agent"], sample, hparams, update_key)
            jax.block_until_ready(metrics)

    for _ in range(batch + 10):  # fill one batch and compile
        one_step()

    def run():
        for _ in range(steps):
            one_step()

    return median_rate(run, steps, repeats)


def ours_rate(config, repeats: int, seed: int = 0):
    parts = build(config)
    run_chunk = jax.jit(parts.trainer.run_chunk, donate_argnums=0)
    holder = {"s": jax.jit(parts.trainer.init)(jax.random.key(seed), parts.hparams)}

    def run():
        holder["s"], metrics = run_chunk(holder["s"], parts.hparams)
        jax.block_until_ready(metrics)

    # compile, and pass learning_starts so every timed chunk does its full updates
    while int(holder["s"].env_steps) < config.learning_starts + 1:
        run()
    return median_rate(run, config.steps_per_chunk * config.num_envs, repeats)


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--presets", nargs="+", default=["default", "paper"])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--baseline-steps", type=int, default=1500)
    args = parser.parse_args()
    print(f"hardware: {hardware()}")
    rows = []
    for preset in args.presets:
        # learning_starts = one chunk, so timing starts with the learner already running
        config = validate(from_preset(preset, learning_starts=4000, steps_per_chunk=250))
        base, base_all = baseline_rate(config, args.baseline_steps, args.repeats)
        ours, ours_all = ours_rate(config, args.repeats)
        row = {
            "preset": preset,
            "batch_size": config.batch_size,
            "update_ratio": 1.0,
            "num_envs": config.num_envs,
            "physics": config.physics,
            "baseline_steps_per_s": base,
            "baseline_all": base_all,
            "ours_steps_per_s": ours,
            "ours_all": ours_all,
            "ratio": ours / base,
        }
        rows.append(row)
        print(
            f"preset {preset} (batch {config.batch_size}, 1 update per env step): "
            f"CleanRL-style {base:,.0f} env steps/s | jaxrl_hb {ours:,.0f} env steps/s "
            f"({config.num_envs} MJX envs, {config.physics}) | ratio {ours / base:.2f}x",
            flush=True,
        )
    write_result(
        "train_throughput", {"command": " ".join(sys.argv), "hardware": hardware(), "rows": rows}
    )


if __name__ == "__main__":
    main()
