"""Env throughput: MJX Hopper (random actions inside lax.scan) at 1..1024 envs beside
native MuJoCo Hopper-v5 through gymnasium (one env, Python loop), in one run.

    python benchmarks/env_throughput.py [--envs 1 64 256 1024] [--repeats 3]
"""

import argparse
import sys
import time

import gymnasium as gym
import jax
import numpy as np

sys.path.insert(0, __import__("os").path.dirname(__file__))
from jaxrl_hb.envs.hopper import HopperMJX  # noqa: E402

from common import hardware, median_rate, write_result  # noqa: E402


def mjx_rate(num_envs: int, physics: str, steps: int, repeats: int):
    env = HopperMJX(num_envs=num_envs, physics=physics)

    @jax.jit
    def rollout(state, key):
        def body(s, k):
            action = jax.random.uniform(k, (num_envs, 3), minval=-1, maxval=1)
            return env.step(s, action), None

        return jax.lax.scan(body, state, jax.random.split(key, steps))[0]

    state = env.reset(jax.random.key(0))
    start = time.perf_counter()
    state = jax.block_until_ready(rollout(state, jax.random.key(1)))
    compile_s = time.perf_counter() - start
    holder = {"s": state}

    def run():
        holder["s"] = jax.block_until_ready(rollout(holder["s"], jax.random.key(2)))

    rate, rates = median_rate(run, steps * num_envs, repeats)
    return rate, rates, compile_s


def native_rate(steps: int, repeats: int):
    env = gym.make("Hopper-v5")
    env.reset(seed=0)
    rng = np.random.default_rng(0)

    def run():
        for _ in range(steps):
            _, _, term, trunc, _ = env.step(rng.uniform(-1, 1, 3))
            if term or trunc:
                env.reset()

    return median_rate(run, steps, repeats)


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--envs", type=int, nargs="+", default=[1, 64, 256, 1024])
    parser.add_argument("--physics", default="rk4-4iter", help="measured at every --envs")
    parser.add_argument(
        "--other-physics",
        nargs="*",
        default=["v5", "euler-4iter"],
        help="also measured, at --other-envs only",
    )
    parser.add_argument("--other-envs", type=int, default=64)
    parser.add_argument("--tag", default="", help="suffix of the result file name")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    rows = []
    native, native_all = native_rate(5000, args.repeats)
    rows.append(
        {
            "env": "gymnasium Hopper-v5 (native MuJoCo)",
            "envs": 1,
            "steps_per_s": native,
            "all": native_all,
        }
    )
    print(f"hardware: {hardware()}")
    print(f"{'env':42s} {'envs':>5s} {'env steps/s':>12s} {'vs native':>9s} {'compile s':>9s}")
    print(f"{rows[0]['env']:42s} {1:5d} {native:12,.0f} {1.0:9.2f}")
    runs = [(args.physics, n) for n in args.envs]
    runs += [(p, args.other_envs) for p in args.other_physics]
    for physics, n in runs:
        steps = max(20, min(200, 20_000 // n))
        rate, rates, compile_s = mjx_rate(n, physics, steps, args.repeats)
        name = f"MJX Hopper, physics={physics}"
        rows.append(
            {"env": name, "envs": n, "steps_per_s": rate, "all": rates, "compile_s": compile_s}
        )
        print(f"{name:42s} {n:5d} {rate:12,.0f} {rate / native:9.2f} {compile_s:9.1f}", flush=True)
        # written after every row, so an interrupted run keeps what it measured
        write_result(
            "env_throughput" + args.tag,
            {"command": " ".join(sys.argv), "hardware": hardware(), "rows": rows},
        )


if __name__ == "__main__":
    main()
