"""DQN on Breakout: agent steps/s of the whole training system, ours vs a CleanRL-style loop.

Both learn at train frequency 4 (one update of batch 32 per 4 agent steps) with the same
Nature CNN, the same `agent.update` and the same ALE vector env (4 envs):
  ours      - `python -m jaxrl_hb.run`'s runtime: env steps through the io_callback,
              replay writes and updates inside one jitted chunk, for several chunk designs
              (periods per chunk x unroll);
  baseline  - the host steps ALE from Python, keeps a numpy uint8 replay of obs and
              next-obs stacks, and calls a jitted act and a jitted update (CleanRL's shape).
Repeats are interleaved and the median is reported.

    python benchmarks/dqn_throughput.py [--repeats 3] [--chunks 4] [--designs 1:1,8:8,16:16,16:1]
"""

import dataclasses
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from benchmarks.common import warmed_dqn_runtime, write_result  # noqa: E402
from jaxrl_hb.algos.dqn.agent import make_dqn  # noqa: E402
from jaxrl_hb.algos.dqn.networks import NatureQNetwork  # noqa: E402
from jaxrl_hb.core.errors import OneLineParser  # noqa: E402
from jaxrl_hb.core.trees import Transition  # noqa: E402
from jaxrl_hb.envs.atari import BreakoutHost  # noqa: E402
from jaxrl_hb.launch.config import from_preset, to_hparams, validate  # noqa: E402

WARM_STEPS = 2_000  # replay filled before timing; every timed step learns


def ours_rate(config, chunks: int, lane_configs=None) -> tuple[callable, callable]:
    """measure() -> agent steps/s per lane of `python -m jaxrl_hb.run`'s runtime; close()."""
    runtime, state, hparams = warmed_dqn_runtime(config, lane_configs)
    holder = {"state": state}

    def measure() -> float:
        start = time.perf_counter()
        for _ in range(chunks):
            holder["state"], metrics = runtime.run_chunk(holder["state"], hparams)
        jax.block_until_ready(metrics)
        return chunks * config.env_steps_per_chunk / (time.perf_counter() - start)

    return measure, runtime.close


def baseline(config, steps: int):
    """A Python-loop DQN in CleanRL's shape; returns measure() -> agent steps/s."""
    envs = config.num_envs
    host = BreakoutHost(envs)
    agent = make_dqn(NatureQNetwork(4), jnp.zeros((4, 84, 84), jnp.uint8), 4, config.double_dqn)
    hparams = to_hparams(config)
    capacity = 50_000  # stacks of obs and next obs: 8 frames per transition
    obs_buf = np.zeros((capacity, 4, 84, 84), np.uint8)
    next_buf = np.zeros_like(obs_buf)
    act_buf = np.zeros(capacity, np.int32)
    rew_buf = np.zeros(capacity, np.float32)
    term_buf = np.zeros(capacity, bool)
    act = jax.jit(agent.act)
    update = jax.jit(agent.update)
    rng = np.random.default_rng(0)
    holder = {
        "agent": agent.init(jax.random.key(0), hparams),
        "obs": host.reset(np.arange(envs)),
        "pos": 0,
        "size": 0,
        "key": jax.random.key(1),
        "step": 0,
    }

    def env_step():
        h = holder
        h["key"], key = jax.random.split(h["key"])
        action = np.asarray(act(h["agent"], h["obs"], key, hparams, h["step"]))
        out = host.step(action)
        valid = ~out.first  # ALE's auto-reset step is no transition
        for e in np.flatnonzero(valid):
            i = h["pos"]
            obs_buf[i], next_buf[i], act_buf[i] = h["obs"][e], out.obs[e], action[e]
            rew_buf[i], term_buf[i] = np.clip(out.reward[e], -1, 1), out.terminated[e]
            h["pos"], h["size"] = (i + 1) % capacity, min(h["size"] + 1, capacity)
        h["obs"] = out.obs
        h["step"] += envs

    def learn():
        h = holder
        idx = rng.integers(0, h["size"], config.batch_size)
        batch = Transition(
            obs=obs_buf[idx],
            action=act_buf[idx],
            reward=rew_buf[idx],
            next_obs=next_buf[idx],
            terminated=term_buf[idx],
        )
        h["key"], key = jax.random.split(h["key"])
        h["agent"], metrics = update(h["agent"], batch, hparams, key)
        return metrics

    for _ in range(WARM_STEPS // envs):
        env_step()
    jax.block_until_ready(learn())

    def measure() -> float:
        start = time.perf_counter()
        since_update, metrics = 0, None
        for _ in range(steps // envs):
            env_step()
            since_update += envs
            while since_update >= config.train_frequency:
                metrics = learn()
                since_update -= config.train_frequency
        jax.block_until_ready(metrics)
        return steps / (time.perf_counter() - start)

    return measure, host.close


def main():
    parser = OneLineParser()
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--chunks", type=int, default=4)
    parser.add_argument("--designs", default="1:1,8:1,8:8,16:16", help="periods:unroll,...")
    parser.add_argument("--name", default="dqn_throughput", help="results/<name>.json")
    args = parser.parse_args()

    base = validate(
        from_preset("nature", algo="dqn", memory_size=50_000, learning_starts=WARM_STEPS)
    )
    designs = [tuple(int(v) for v in d.split(":")) for d in args.designs.split(",")]
    measures = {}
    closers = []
    for periods, unroll in designs:
        config = dataclasses.replace(base, periods_per_chunk=periods, chunk_unroll=unroll)
        start = time.perf_counter()
        measures[f"ours periods={periods} unroll={unroll}"], close = ours_rate(config, args.chunks)
        closers.append(close)
        print(f"built periods={periods} unroll={unroll} in {time.perf_counter() - start:.0f}s")
    steps = args.chunks * 16 * base.num_envs
    measures["cleanrl-style baseline"], close = baseline(base, steps)
    closers.append(close)

    rates = {name: [] for name in measures}
    for repeat in range(args.repeats):
        for name, measure in measures.items():
            rates[name].append(measure())
            print(f"repeat {repeat}: {name}: {rates[name][-1]:.1f} agent steps/s", flush=True)
    medians = {name: float(np.median(r)) for name, r in rates.items()}
    base_rate = medians["cleanrl-style baseline"]
    print(f"\n{'design':40s} {'agent steps/s':>14s} {'vs baseline':>12s}")
    for name, rate in medians.items():
        print(f"{name:40s} {rate:14.1f} {rate / base_rate:11.2f}x")
    for close in closers:
        close()
    write_result(
        args.name,
        {
            "rates": rates,
            "medians": medians,
        },
    )


if __name__ == "__main__":
    main()
