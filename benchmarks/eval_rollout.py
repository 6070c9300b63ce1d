"""Greedy Hopper evaluation: the early-stopping while loop against the fixed-length scan.

Both run `--eval-episodes` greedy episodes per lane, vmapped over lanes as in training
(`policy.evaluate`). The scan steps all 1000 env steps whatever happens; the while loop
(`rollout.greedy_episodes`, what evaluation runs now) stops when the last episode ends.
Prints each side's median seconds over interleaved repeats, the ratio, and whether the
returns and lengths are identical.

    python benchmarks/eval_rollout.py [--run-dir DIR] [--lanes 3] [--repeats 3]

With --run-dir, the agents are the first --lanes lanes of that DDPG run's latest
checkpoint (realistic episode lengths); without, fresh default-preset agents (episodes
end within a few dozen steps: the largest saving).
"""

import os
import statistics
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import jax  # noqa: E402
import numpy as np  # noqa: E402

from benchmarks.common import hardware, write_result  # noqa: E402
from jaxrl_hb.core.errors import OneLineParser  # noqa: E402
from jaxrl_hb.launch.config import (  # noqa: E402
    allocation,
    from_preset,
    lane_keys,
    lanes,
    load_run_config,
    stack_lanes,
    validate,
)


def build(run_dir: str | None, num_lanes: int):
    """(evaluate, scan_evaluate, agent_state [lanes], eval_keys [lanes], description):
    `evaluate` is `policy.evaluate` (the early-stopping loop), `scan_evaluate` the old
    fixed-length rollout of the same agents."""
    from jaxrl_hb.algos.ddpg.recipe import build_policy
    from jaxrl_hb.engine.rollout import make_evaluate
    from jaxrl_hb.envs.hopper import HopperMJX
    from jaxrl_hb.launch.evaluate import load_agent
    from jaxrl_hb.store import checkpoint, rundir

    if run_dir:
        config = load_run_config(run_dir, "run-dir")
        lane_configs = lanes(validate(config))[:num_lanes]
    else:
        config = validate(from_preset("default", algo="ddpg", seeds=num_lanes))
        lane_configs = lanes(config)
    policy = build_policy(allocation(config), lane_configs)
    hparams = stack_lanes(lane_configs)
    train_keys, eval_keys = lane_keys(lane_configs)
    if run_dir:
        # A checkpoint restores whole (all its lanes); the first num_lanes are kept. Only
        # policy.agent's init is used for the template, the same for any lane count.
        every_lane = lanes(validate(config))
        step = checkpoint.latest_step(os.path.join(run_dir, rundir.CHECKPOINT_DIR))
        agent_state = load_agent(policy, every_lane, stack_lanes(every_lane), run_dir, step)
        agent_state = jax.tree.map(lambda x: x[: len(lane_configs)], agent_state)
        what = f"{run_dir} checkpoint {step:,}, lanes 0..{len(lane_configs) - 1}"
    else:
        agent_state = jax.jit(jax.vmap(policy.agent.init))(train_keys, hparams)
        what = f"fresh default-preset agents, {len(lane_configs)} lanes"
    env = HopperMJX(num_envs=config.eval_episodes, physics=config.physics)
    full = make_evaluate(env, policy.agent, record=lambda state: ())
    scan_evaluate = jax.jit(jax.vmap(lambda a, k: full(a, k)[:2]))
    return policy.evaluate, scan_evaluate, agent_state, eval_keys, what


def main() -> None:
    parser = OneLineParser(description=__doc__.split("\n")[0])
    parser.add_argument("--run-dir", help="a DDPG run directory with a checkpoint")
    parser.add_argument("--lanes", type=int, default=3, help="lanes evaluated (default 3)")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    evaluate, scan_evaluate, agent_state, keys, what = build(args.run_dir, args.lanes)
    sides = {"while (now)": evaluate, "scan (before)": scan_evaluate}
    results = {name: jax.device_get(fn(agent_state, keys)) for name, fn in sides.items()}
    seconds = {name: [] for name in sides}
    for _ in range(args.repeats):  # interleaved, after the compile above
        for name, fn in sides.items():
            start = time.perf_counter()
            jax.block_until_ready(fn(agent_state, keys))
            seconds[name].append(time.perf_counter() - start)
    (returns, lengths), (scan_returns, scan_lengths) = results.values()
    same = bool(np.array_equal(returns, scan_returns) and np.array_equal(lengths, scan_lengths))
    medians = {name: statistics.median(s) for name, s in seconds.items()}
    ratio = medians["scan (before)"] / medians["while (now)"]
    print(f"{hardware()}\n{what}: {lengths.size} episodes")
    print(f"episode lengths: mean {lengths.mean():.0f}, longest {lengths.max()} (of 1000)")
    for name, s in seconds.items():
        print(f"{name:14s} median {medians[name]:.2f} s  ({', '.join(f'{x:.2f}' for x in s)})")
    print(f"speed-up {ratio:.2f}x; returns and lengths identical: {same}")
    write_result(
        "eval_rollout" + ("_checkpoint" if args.run_dir else "_fresh"),
        {
            "agents": what,
            "mean_length": float(lengths.mean()),
            "longest": int(lengths.max()),
            "seconds": seconds,
            "speedup": ratio,
            "identical": same,
        },
    )


if __name__ == "__main__":
    main()
