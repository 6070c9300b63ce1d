"""Training throughput: our jitted loop (MJX Hopper, device replay, updates inside
lax.scan) against a CleanRL-shaped baseline written here, env steps/s side by side in one
run, repeats interleaved, medians reported.

The baseline steps gymnasium's Hopper-v5 (native MuJoCo) from Python with a numpy
replay and the same networks, batch and update ratio. As CleanRL's TD3 does, it calls a
jitted critic update on every env step and a jitted actor-and-target update on every
`policy_delay`-th (the same `make_td3_learner` steps our agent is built from).

    python benchmarks/train_throughput.py [--presets default paper] [--repeats 3]
        [--no-critic-layer-norm]   # TD3 as published: no LayerNorm in the critic
"""

import os
import statistics
import sys
import time

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
import optax

sys.path.insert(0, os.path.dirname(__file__))
from jaxrl_hb.algos.ddpg.recipe import build  # noqa: E402
from jaxrl_hb.core.errors import OneLineParser  # noqa: E402
from jaxrl_hb.core.trees import Transition  # noqa: E402
from jaxrl_hb.launch.config import from_preset, to_hparams, validate  # noqa: E402

from common import hardware, write_result  # noqa: E402


def baseline(config, seed: int = 0):
    """CleanRL-shaped TD3/DDPG: one native env, Python loop, numpy ring buffer, jitted
    critic step every env step and actor step every policy_delay-th. Returns one_step()."""
    from jaxrl_hb.algos.ddpg.agent import make_td3_learner
    from jaxrl_hb.algos.ddpg.networks import Actor, Critic

    agent = build(config).agent  # for `act` (uniform before learning_starts, then noise)
    adam = optax.scale_by_adam(b1=config.adam_beta1)
    learner = make_td3_learner(
        Actor(tuple(config.actor_hidden), 3),
        Critic(tuple(config.critic_hidden), config.critic_layer_norm),
        11,
        3,
        2 if config.twin_critics else 1,
        -1.0,
        1.0,
        adam,
    )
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
    critic_step = jax.jit(lambda st, b, hp, k: learner.critic_step(st, b, hp, k)[:2])
    actor_step = jax.jit(learner.actor_step)
    rng = np.random.default_rng(seed)
    key, update_base_key = jax.random.split(jax.random.key(seed))
    state = {"agent": learner.init(key), "obs": obs, "pos": 0, "size": 0, "step": 0}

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
            s["agent"], loss = critic_step(s["agent"], sample, hparams, update_key)
            if s["step"] % config.policy_delay == 0:
                s["agent"], loss = actor_step(s["agent"], sample.obs, hparams)
            jax.block_until_ready(loss)

    for _ in range(batch + 10):  # fill one batch and compile
        one_step()
    return one_step


def ours(config, seed: int = 0):
    """Our training loop, compiled and past learning_starts; returns run_one_chunk()."""
    parts = build(config)
    run_chunk = jax.jit(parts.trainer.run_chunk, donate_argnums=0)
    # One lane: the loop's every leaf carries a leading [1] axis.
    hparams = jax.tree.map(lambda x: x[None], parts.hparams)
    holder = {"s": jax.jit(parts.trainer.init)(jax.random.key(seed)[None], hparams)}

    def run():
        holder["s"], metrics = run_chunk(holder["s"], hparams)
        jax.block_until_ready(metrics)

    # compile, and pass learning_starts so every timed chunk does its full updates
    while int(holder["s"].env_steps[0]) < config.learning_starts + 1:
        run()
    return run


def interleaved_rates(runs: dict, work: dict, repeats: int) -> dict:
    """{name: (median rate, all rates)}: each repeat times every run once, in turn."""
    rates = {name: [] for name in runs}
    for _ in range(repeats):
        for name, run in runs.items():
            start = time.perf_counter()
            run()
            rates[name].append(work[name] / (time.perf_counter() - start))
    return {name: (statistics.median(r), r) for name, r in rates.items()}


def main():
    parser = OneLineParser()
    parser.add_argument("--presets", nargs="+", default=["default", "paper"])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--baseline-steps", type=int, default=1500)
    parser.add_argument(
        "--no-critic-layer-norm", action="store_true", help="TD3 as published (both sides)"
    )
    args = parser.parse_args()
    print(f"hardware: {hardware()}")
    rows = []
    for preset in args.presets:
        # learning_starts = one chunk, so timing starts with the learner already running
        overrides = dict(learning_starts=4000, periods_per_chunk=250)
        if args.no_critic_layer_norm:
            overrides["critic_layer_norm"] = False
        config = validate(from_preset(preset, **overrides))
        one_step, chunk = baseline(config), ours(config)
        runs = {
            "baseline": lambda: [one_step() for _ in range(args.baseline_steps)],
            "ours": chunk,
        }
        work = {"baseline": args.baseline_steps, "ours": config.periods_per_chunk * config.num_envs}
        rates = interleaved_rates(runs, work, args.repeats)
        (base, base_all), (ours_rate, ours_all) = rates["baseline"], rates["ours"]
        row = {
            "preset": preset,
            "batch_size": config.batch_size,
            "update_ratio": 1.0,
            "num_envs": config.num_envs,
            "physics": config.physics,
            "baseline_steps_per_s": base,
            "baseline_all": base_all,
            "critic_layer_norm": config.critic_layer_norm,
            "policy_delay": config.policy_delay,
            "ours_steps_per_s": ours_rate,
            "ours_all": ours_all,
            "ratio": ours_rate / base,
        }
        rows.append(row)
        print(
            f"preset {preset} (batch {config.batch_size}, 1 update per env step, policy "
            f"delay {config.policy_delay}, critic LayerNorm {config.critic_layer_norm}): "
            f"CleanRL-shaped {base:,.0f} env steps/s | jaxrl_hb {ours_rate:,.0f} env steps/s "
            f"({config.num_envs} MJX envs, {config.physics}) | ratio {ours_rate / base:.2f}x",
            flush=True,
        )
    write_result(
        "train_throughput", {"command": " ".join(sys.argv), "hardware": hardware(), "rows": rows}
    )


if __name__ == "__main__":
    main()
