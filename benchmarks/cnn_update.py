"""One DQN gradient update (Nature CNN, batch 32) for N lanes: vmapped against unrolled.

Isolates what `benchmarks/lane_batching.py` measures in the whole training loop: the
real `agent.update` (double DQN, Huber loss, Adam) on random uint8 stacks, for each lane
count jitted two ways, `loop.lane_map` with `unrolled=False` (one vmap: XLA makes
the batched kernels a grouped convolution) and `unrolled=True`. Repeats interleaved,
medians reported, per lane update and for all lanes.

    python benchmarks/cnn_update.py [--lanes 1,2,6] [--repeats 5] [--calls 5]
        [--presets default,data-efficient]   # each preset's update (1 lane), side by side
        [--compute-dtypes float32,bfloat16]  # with --presets: each preset in each dtype
        [--batch-sizes 32,16]                # the default preset's update per batch size
        [--head-widths 256,128 --batch-size 16 --reset-every 40000]
                                             # the default preset's update per head width
"""

import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from benchmarks.common import write_result  # noqa: E402
from jaxrl_hb.algos import ALGOS  # noqa: E402
from jaxrl_hb.core.errors import OneLineParser  # noqa: E402
from jaxrl_hb.core.trees import Transition  # noqa: E402
from jaxrl_hb.engine.loop import lane_map  # noqa: E402
from jaxrl_hb.launch.config import (  # noqa: E402
    from_preset,
    lanes,
    stack_lanes,  # noqa: E402
    validate,
)

BATCH = 32


def random_batches(
    num_lanes: int, seed: int = 0, n_step: int = 1, batch: int = BATCH
) -> Transition:
    """Transition with leaves [lanes, batch, ...]: uint8 stacks [4, 84, 84], as replay
    gives (with an n-step replay's `discount` when n_step > 1)."""
    rng = np.random.default_rng(seed)
    stacks = lambda: rng.integers(0, 256, (num_lanes, batch, 4, 84, 84), np.uint8)  # noqa: E731
    terminated = rng.random((num_lanes, batch)) < 0.05
    discount = np.where(terminated, 0.0, 0.99**n_step).astype(np.float32)
    return Transition(
        obs=jnp.asarray(stacks()),
        action=jnp.asarray(rng.integers(0, 4, (num_lanes, batch)), jnp.int32),
        reward=jnp.asarray(rng.integers(0, 2, (num_lanes, batch)), jnp.float32),
        next_obs=jnp.asarray(stacks()),
        terminated=jnp.asarray(terminated),
        discount=jnp.asarray(discount) if n_step > 1 else None,
    )


def build(num_lanes: int, unrolled: bool, preset: str = "default", **overrides):
    """A jitted call doing one update in every lane, with its inputs; returns call().
    overrides: config fields set on top of the preset (e.g. compute_dtype)."""
    config = validate(from_preset(preset, algo="dqn", seeds=num_lanes, **overrides))
    lane_configs = lanes(config)
    agent = ALGOS["dqn"].build_agent(config)
    hparams = stack_lanes(lane_configs)
    keys = jax.random.split(jax.random.key(0), num_lanes)
    state = jax.vmap(agent.init)(keys, hparams)
    batch = random_batches(num_lanes, n_step=config.n_step, batch=config.batch_size)
    update = jax.jit(lane_map(agent.update, num_lanes, unrolled))

    def call():
        return update(state, batch, hparams, keys)

    jax.block_until_ready(call())  # compile
    return call


def main():
    parser = OneLineParser()
    parser.add_argument("--lanes", default="1,2,6", help="lane counts, comma separated")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--calls", type=int, default=5, help="updates per timed repeat")
    parser.add_argument(
        "--presets", default="", help="compare these DQN presets' updates at 1 lane instead"
    )
    parser.add_argument(
        "--compute-dtypes", default="", help="with --presets: each preset in these dtypes"
    )
    parser.add_argument(
        "--reset-every",
        type=int,
        default=0,
        help="compare the default preset's update with --reset-every this (and 0) at "
        "each --lanes count, unrolled and vmapped",
    )
    parser.add_argument(
        "--batch-sizes",
        default="",
        help="compare the default preset's update at these batch sizes (comma separated) "
        "at each --lanes count, unrolled",
    )
    parser.add_argument(
        "--head-widths",
        default="",
        help="compare the default preset's update (1 lane) at these --head-width values "
        "(comma separated), at --batch-size and --reset-every",
    )
    parser.add_argument("--batch-size", type=int, default=BATCH, help="with --head-widths")
    args = parser.parse_args()
    if args.head_widths:
        widths = [int(n) for n in args.head_widths.split(",")]
        overrides = {"batch_size": args.batch_size, "reset_every": args.reset_every}
        return compare_head_widths(widths, overrides, args.repeats, args.calls)
    if args.batch_sizes:
        counts = [int(n) for n in args.lanes.split(",")]
        sizes = [int(n) for n in args.batch_sizes.split(",")]
        return compare_batch_sizes(counts, sizes, args.repeats, args.calls)
    if args.reset_every:
        counts = [int(n) for n in args.lanes.split(",")]
        return compare_resets(counts, args.reset_every, args.repeats, args.calls)
    if args.presets and args.compute_dtypes:
        dtypes = args.compute_dtypes.split(",")
        return compare_dtypes(args.presets.split(","), dtypes, args.repeats, args.calls)
    if args.presets:
        return compare_presets(args.presets.split(","), args.repeats, args.calls)

    calls = {}
    for count in (int(n) for n in args.lanes.split(",")):
        for unrolled in (False, True) if count > 1 else (True,):
            calls[(count, "unroll" if unrolled else "vmap")] = build(count, unrolled)
    seconds = time_calls(calls, args.repeats, args.calls)
    header = ("lanes", "mapping", "ms, all lanes", "ms per lane", "vs vmap")
    print("\n{:>5s} {:>8s} {:>14s} {:>12s} {:>8s}".format(*header))
    medians = {}
    for (count, mapping), times in seconds.items():
        ms = 1000 * float(np.median(times))
        medians[f"{count} lanes, {mapping}"] = ms
        vmapped = medians.get(f"{count} lanes, vmap")
        ratio = f"{vmapped / ms:7.2f}x" if vmapped and mapping == "unroll" else ""
        print(f"{count:5d} {mapping:>8s} {ms:14.1f} {ms / count:12.1f} {ratio:>8s}")
    write_result(
        "cnn_update",
        {
            "median_ms_all_lanes": medians,
            "seconds": {f"{c} lanes, {m}": t for (c, m), t in seconds.items()},
        },
    )


def time_calls(calls: dict, repeats: int, per_repeat: int) -> dict:
    """{case: [seconds per call]} over `repeats` interleaved rounds of `per_repeat` calls."""
    seconds = {case: [] for case in calls}
    for _ in range(repeats):
        for case, call in calls.items():
            start = time.perf_counter()
            for _ in range(per_repeat):
                out = call()
            jax.block_until_ready(out)
            seconds[case].append((time.perf_counter() - start) / per_repeat)
    return seconds


def median_ms(cases: dict, repeats: int, per_repeat: int) -> tuple[dict, dict]:
    """({case: [seconds per call]}, {case: median ms per call}) of `time_calls`."""
    seconds = time_calls(cases, repeats, per_repeat)
    return seconds, {case: 1000 * float(np.median(t)) for case, t in seconds.items()}


def compare_presets(presets: list, repeats: int, per_repeat: int):
    """One lane's update of each preset, interleaved; ms and ratio to the first."""
    seconds, medians = median_ms({p: build(1, True, p) for p in presets}, repeats, per_repeat)
    print(f"\n{'preset':>16s} {'ms/update':>10s} {'vs ' + presets[0]:>14s}")
    for preset, ms in medians.items():
        print(f"{preset:>16s} {ms:10.1f} {medians[presets[0]] / ms:13.2f}x")
    write_result("cnn_update_presets", {"median_ms": medians, "seconds": seconds})


def compare_dtypes(presets: list, dtypes: list, repeats: int, per_repeat: int):
    """One lane's update of each preset in each compute dtype, interleaved; ms and the
    speed-up of each dtype over the first (float32) for the same preset."""
    cases = {(p, d): build(1, True, p, compute_dtype=d) for p in presets for d in dtypes}
    seconds, medians = median_ms(cases, repeats, per_repeat)
    print(f"\n{'preset':>16s} {'dtype':>9s} {'ms/update':>10s} {'vs ' + dtypes[0]:>14s}")
    for (preset, dtype), ms in medians.items():
        print(f"{preset:>16s} {dtype:>9s} {ms:10.1f} {medians[(preset, dtypes[0])] / ms:13.2f}x")
    write_result(
        "cnn_update_dtypes",
        {
            "median_ms": {f"{p} {d}": ms for (p, d), ms in medians.items()},
            "seconds": {f"{p} {d}": t for (p, d), t in seconds.items()},
        },
    )


def compare_batch_sizes(counts: list, sizes: list, repeats: int, per_repeat: int):
    """The default preset's update at each batch size, interleaved, per lane count
    (lanes unrolled, as on CPU): ms per call and its cost relative to the first size."""
    cases = {(c, b): build(c, True, batch_size=b) for c in counts for b in sizes}
    _, medians = median_ms(cases, repeats, per_repeat)
    print(f"\n{'lanes':>5s} {'batch':>6s} {'ms per call':>12s} {'vs batch ' + str(sizes[0]):>13s}")
    for (count, size), ms in medians.items():
        print(f"{count:5d} {size:6d} {ms:12.1f} {ms / medians[(count, sizes[0])]:12.2f}x")
    write_result(
        "cnn_update_batch_sizes",
        {"median_ms": {f"{c} lanes, batch {b}": ms for (c, b), ms in medians.items()}},
    )


def compare_head_widths(widths: list, overrides: dict, repeats: int, per_repeat: int):
    """One lane's update of the default preset (with `overrides`) at each head width,
    interleaved: ms per update and the speed-up over the first width."""
    cases = {w: build(1, True, head_width=w, **overrides) for w in widths}
    seconds, medians = median_ms(cases, repeats, per_repeat)
    print(f"\n{'head width':>10s} {'ms/update':>10s} {'vs ' + str(widths[0]):>8s}")
    for width, ms in medians.items():
        print(f"{width:10d} {ms:10.1f} {medians[widths[0]] / ms:7.2f}x")
    write_result(
        "cnn_update_head_widths",
        {
            "overrides": overrides,
            "median_ms": {f"head_width={w}": ms for w, ms in medians.items()},
            "seconds": {f"head_width={w}": t for w, t in seconds.items()},
        },
    )


def compare_resets(counts: list, every: int, repeats: int, per_repeat: int):
    """The default preset's update without and with head resets every `every` updates,
    interleaved, per lane count and lane mapping: a reset is a `lax.cond` on the update
    count, which a lane vmap turns into a select that draws fresh layers every update."""
    cases = {}
    for count in counts:
        for mapping in ("unroll", "vmap") if count > 1 else ("unroll",):
            for reset in (0, every):
                cases[(count, mapping, reset)] = build(
                    count, mapping == "unroll", reset_every=reset
                )
    _, medians = median_ms(cases, repeats, per_repeat)
    print(
        f"\n{'lanes':>5s} {'mapping':>8s} {'ms, no resets':>14s} {'ms, resets':>11s} {'cost':>6s}"
    )
    for count, mapping, reset in medians:
        if reset:
            base, ms = medians[(count, mapping, 0)], medians[(count, mapping, reset)]
            print(f"{count:5d} {mapping:>8s} {base:14.1f} {ms:11.1f} {ms / base:5.2f}x")
    write_result(
        "cnn_update_resets",
        {
            "median_ms": {
                f"{c} lanes, {m}, reset_every={r}": ms for (c, m, r), ms in medians.items()
            }
        },
    )


if __name__ == "__main__":
    main()
