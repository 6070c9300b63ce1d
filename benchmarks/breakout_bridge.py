"""Breakout env steps from inside a jitted `lax.scan`: ordered io_callback vs ALE's XLA FFI.

Random actions, no learner: what each bridge costs per agent step. The io_callback path
is `jaxrl_hb.envs.host_bridge.make_host_step` over `BreakoutHost` (what training uses, with its life
and score bookkeeping); the FFI path is `AtariVectorEnv(...).xla()`'s step threaded
through the scan by its handle. A plain Python loop over `BreakoutHost.step` is the
reference. Medians of interleaved repeats.

    python benchmarks/breakout_bridge.py [--envs 4] [--steps 500] [--repeats 3]
"""

import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from benchmarks.common import hardware, write_result  # noqa: E402
from jaxrl_hb.core.errors import OneLineParser  # noqa: E402
from jaxrl_hb.envs.atari import BreakoutHost  # noqa: E402
from jaxrl_hb.envs.host_bridge import make_host_step  # noqa: E402


def callback_rate(envs: int, steps: int):
    host = BreakoutHost(envs)
    host.reset(np.arange(envs))
    host_step = make_host_step(host)

    @jax.jit
    def rollout(key):
        def step(key, _):
            key, action_key = jax.random.split(key)
            out = host_step(jax.random.randint(action_key, (envs,), 0, 4))
            return key, out.reward.sum()

        return jax.lax.scan(step, key, None, length=steps)[1].sum()

    jax.block_until_ready(rollout(jax.random.key(0)))

    def measure():
        start = time.perf_counter()
        jax.block_until_ready(rollout(jax.random.key(1)))
        return steps * envs / (time.perf_counter() - start)

    return measure, host.close


def ffi_rate(envs: int, steps: int):
    from ale_py.vector_env import AtariVectorEnv

    env = AtariVectorEnv(game="breakout", num_envs=envs, autoreset_mode="NextStep")
    handle, reset, step_fn = env.xla()
    handle, _ = reset(handle)

    @jax.jit
    def rollout(handle, key):
        def step(carry, _):
            handle, key = carry
            key, action_key = jax.random.split(key)
            actions = jax.random.randint(action_key, (envs,), 0, 4, jnp.int32)
            handle, (obs, reward, terminated, truncated, info) = step_fn(handle, actions)
            return (handle, key), reward.sum()

        (handle, _), rewards = jax.lax.scan(step, (handle, key), None, length=steps)
        return handle, rewards.sum()

    holder = {"handle": handle}
    holder["handle"], total = rollout(holder["handle"], jax.random.key(0))
    jax.block_until_ready(total)

    def measure():
        start = time.perf_counter()
        holder["handle"], total = rollout(holder["handle"], jax.random.key(1))
        jax.block_until_ready(total)
        return steps * envs / (time.perf_counter() - start)

    return measure, env.close


def python_rate(envs: int, steps: int):
    host = BreakoutHost(envs)
    host.reset(np.arange(envs))
    rng = np.random.default_rng(0)

    def measure():
        start = time.perf_counter()
        for _ in range(steps):
            host.step(rng.integers(0, 4, envs))
        return steps * envs / (time.perf_counter() - start)

    return measure, host.close


def main():
    parser = OneLineParser()
    parser.add_argument("--envs", type=int, default=4)
    parser.add_argument("--steps", type=int, default=500, help="vector steps per repeat")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    built = {
        "python loop (BreakoutHost.step)": python_rate(args.envs, args.steps),
        "io_callback in lax.scan (jaxrl_hb default)": callback_rate(args.envs, args.steps),
        "ALE XLA FFI in lax.scan": ffi_rate(args.envs, args.steps),
    }
    rates = {name: [] for name in built}
    for _ in range(args.repeats):
        for name, (measure, _) in built.items():
            rates[name].append(measure())
    medians = {name: float(np.median(r)) for name, r in rates.items()}
    reference = medians["python loop (BreakoutHost.step)"]
    print(f"{'bridge':45s} {'agent steps/s':>14s} {'vs python':>10s}   ({args.envs} envs)")
    for name, rate in medians.items():
        print(f"{name:45s} {rate:14.0f} {rate / reference:9.2f}x")
    for _, close in built.values():
        close()
    write_result(
        "breakout_bridge",
        {
            "command": "python benchmarks/breakout_bridge.py " + " ".join(sys.argv[1:]),
            "hardware": hardware(),
            "envs": args.envs,
            "rates": rates,
            "medians": medians,
        },
    )


if __name__ == "__main__":
    main()
