"""DDPG/TD3 gradient updates per second on CPU: the block update against the reference.

For each variant (a preset plus flags), the agent its registry entry builds runs
`--updates` updates inside one jitted `lax.scan` on random Hopper-shaped batches, two ways:
  select: `agent.update` one by one (the actor's step computed on every update and kept
          by a select on every policy_delay-th; what the loop did before blocks),
  block:  `agent.update_block` (policy_delay critic steps, then one actor step).
Repeats are interleaved over variants and ways; medians reported with the ratio.

    python benchmarks/ddpg_update.py [--updates 256] [--repeats 3]
        [--variants default,default:batch_size=100,...] [--name ddpg_update]

Each variant's block update is also costed by XLA (FLOPs per update), so the rate shows
what fraction of the CPU's arithmetic peak the update reaches.
"""

import dataclasses
import os
import statistics
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

from benchmarks.common import hardware, split_variant, variant_complaint, write_result  # noqa: E402
from jaxrl_hb.algos import ALGOS  # noqa: E402
from jaxrl_hb.core.errors import OneLineParser  # noqa: E402
from jaxrl_hb.core.trees import Transition  # noqa: E402
from jaxrl_hb.envs.hopper import HopperMJX  # noqa: E402
from jaxrl_hb.launch.config import from_preset, to_hparams, validate  # noqa: E402

DEFAULT_VARIANTS = "default,default:batch_size=128,default:batch_size=100,paper"
# The settings a variant may name: the fields of a DDPG run config.
DDPG_FIELDS = {f.name for f in dataclasses.fields(from_preset("default", algo="ddpg"))}


def parse_variant(spec: str):
    """'preset:field=value;field=value' -> validated RunConfig (widths as 128x128).
    ValueError, one line naming the entry, for an unknown preset or field or a value
    that does not read as the field's type."""
    complaint = variant_complaint(spec, "--variants", ALGOS["ddpg"].presets, DDPG_FIELDS)
    if complaint:
        raise ValueError(complaint)
    preset, pairs = split_variant(spec, "--variants")
    defaults = from_preset(preset, algo="ddpg")
    overrides = {}
    for name, value in pairs:
        name = name.replace("-", "_")
        current = getattr(defaults, name)
        try:
            if isinstance(current, tuple):
                # widths as 256x256: commas already separate the variants
                overrides[name] = tuple(int(v) for v in value.split("x"))
            elif isinstance(current, bool):
                overrides[name] = value.lower() in ("1", "true")
            else:
                overrides[name] = type(current)(value)
        except ValueError:
            kind = "NxN widths" if isinstance(current, tuple) else type(current).__name__
            raise ValueError(f"--variants {spec!r}: {name}={value!r} is not {kind}") from None
    try:
        return validate(from_preset(preset, algo="ddpg", **overrides))
    except ValueError as e:
        raise ValueError(f"--variants {spec!r}: {e}") from None


def random_batches(num_updates: int, batch: int) -> Transition:
    """Transition with leaves [updates, batch, ...] in Hopper's shapes."""
    keys = jax.random.split(jax.random.key(0), 4)
    obs, act = HopperMJX.obs_dim, HopperMJX.action_dim
    return Transition(
        obs=jax.random.normal(keys[0], (num_updates, batch, obs)),
        action=jax.random.uniform(keys[1], (num_updates, batch, act), minval=-1, maxval=1),
        reward=jax.random.normal(keys[2], (num_updates, batch)),
        next_obs=jax.random.normal(keys[3], (num_updates, batch, obs)),
        terminated=jnp.zeros((num_updates, batch), bool),
    )


def flops_per_update(agent, state, batches, hparams, keys) -> float:
    """XLA's cost analysis of one block update (`agent.update_block`, not scanned, so
    no loop's trip count is in question), divided by the updates in the block."""
    block = agent.block_size
    one_block = jax.tree.map(lambda x: x[:block], (batches, keys))
    compiled = jax.jit(agent.update_block).lower(state, one_block[0], hparams, one_block[1])
    cost = compiled.compile().cost_analysis()
    cost = cost[0] if isinstance(cost, list) else cost  # a list in older jax
    return float(cost["flops"]) / block


def build(config, num_updates: int, way: str):
    """(call() running num_updates updates of config's agent in one scan, `way` as
    above; the FLOPs of one update)."""
    agent = ALGOS[config.algo].build_agent(config)
    hparams = to_hparams(config)
    state = agent.init(jax.random.key(0), hparams)
    batches = random_batches(num_updates, config.batch_size)
    keys = jax.random.split(jax.random.key(1), num_updates)
    block = agent.block_size

    def scan_select(state, batches, keys):
        def one(s, x):
            s, m = agent.update(s, x[0], hparams, x[1])
            return s, m["critic_loss"]

        return jax.lax.scan(one, state, (batches, keys))

    def scan_block(state, batches, keys):
        grouped = jax.tree.map(lambda x: x.reshape(-1, block, *x.shape[1:]), (batches, keys))

        def one(s, x):
            s, m = agent.update_block(s, x[0], hparams, x[1])
            return s, m["critic_loss"]

        return jax.lax.scan(one, state, grouped)

    fn = jax.jit(scan_select if way == "select" else scan_block)
    jax.block_until_ready(fn(state, batches, keys))  # compile

    def call():
        jax.block_until_ready(fn(state, batches, keys))

    return call, flops_per_update(agent, state, batches, hparams, keys)


def main():
    parser = OneLineParser(description=__doc__.splitlines()[0])
    parser.add_argument("--updates", type=int, default=256)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--variants", default=DEFAULT_VARIANTS)
    parser.add_argument(
        "--name", default="ddpg_update", help="the result file: benchmarks/results/NAME.json"
    )
    args = parser.parse_args()
    variants = args.variants.split(",") if "," in args.variants else [args.variants]
    # Variants use ';' between their fields so ',' can separate variants.
    try:
        configs = {spec: parse_variant(spec) for spec in variants}
    except ValueError as e:  # before anything compiles
        parser.error(str(e))
    built = {
        (spec, way): build(config, args.updates, way)
        for spec, config in configs.items()
        for way in ("select", "block")
    }
    calls = {key: call for key, (call, _) in built.items()}
    rates = {key: [] for key in calls}
    for _ in range(args.repeats):
        for key, call in calls.items():
            start = time.perf_counter()
            call()
            rates[key].append(args.updates / (time.perf_counter() - start))
    print(f"{hardware()}; {args.updates} updates per scan, medians of {args.repeats}")
    print(
        f"{'variant':44s} {'select/s':>9s} {'block/s':>9s} {'block/select':>12s} "
        f"{'MFLOP/update':>12s} {'GFLOP/s':>8s}"
    )
    results = {}
    for spec in configs:
        select = statistics.median(rates[(spec, "select")])
        block = statistics.median(rates[(spec, "block")])
        flops = built[(spec, "block")][1]  # of the block update, as the loop runs it
        print(
            f"{spec:44s} {select:9.0f} {block:9.0f} {block / select:11.2f}x "
            f"{flops / 1e6:12.1f} {flops * block / 1e9:8.1f}"
        )
        results[spec] = {
            "select_updates_per_s": select,
            "block_updates_per_s": block,
            "ratio": block / select,
            "block_flops_per_update": flops,
            "block_gflop_per_s": flops * block / 1e9,
            "all_select": rates[(spec, "select")],
            "all_block": rates[(spec, "block")],
        }
    print("written to", write_result(args.name, {"variants": results}))


if __name__ == "__main__":
    main()
