"""One warm-up chunk of the DDPG loop (no env step reaches learning_starts), two ways:
  cond:   the learning chunk, where a lane before its learning_starts computes every update
          and keeps its old agent (a select): what every warm-up chunk cost before the
          static flag,
  static: the warm-up chunk compiled with `learn=False`: no updates in the program.
Both start from the same state and must give the same state (checked). Medians of
interleaved repeats, with the ratio.

    python benchmarks/warmup_chunk.py [--lanes 3] [--repeats 3] [--preset default]
"""

import os
import statistics
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import jax  # noqa: E402
import numpy as np  # noqa: E402

from benchmarks.common import hardware, write_result  # noqa: E402
from jaxrl_hb.algos.ddpg.recipe import build
from jaxrl_hb.core.errors import OneLineParser  # noqa: E402
from jaxrl_hb.launch.config import from_preset, lane_keys, lanes, stack_lanes, validate  # noqa: E402  # noqa: E402


def main():
    parser = OneLineParser(description=__doc__.splitlines()[0])
    parser.add_argument("--lanes", type=int, default=3)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--preset", default="default")
    args = parser.parse_args()
    config = validate(from_preset(args.preset, seeds=args.lanes, learning_starts=10**9))
    lane_configs = lanes(config)
    parts = build(lane_configs[0], len(lane_configs))
    hparams = stack_lanes(lane_configs)
    train_keys, _ = lane_keys(lane_configs)
    state = jax.jit(parts.trainer.init)(train_keys, hparams)
    chunk = {
        way: jax.jit(lambda s, hp, learn=(way == "cond"): parts.trainer.run_chunk(s, hp, learn))
        for way in ("cond", "static")
    }
    outs = {way: jax.block_until_ready(fn(state, hparams)) for way, fn in chunk.items()}
    for a, b in zip(*(jax.tree.leaves(outs[w][0]) for w in chunk), strict=True):
        if not jax.dtypes.issubdtype(a.dtype, jax.dtypes.prng_key):
            np.testing.assert_array_equal(a, b)
    seconds = {way: [] for way in chunk}
    for _ in range(args.repeats):
        for way, fn in chunk.items():
            start = time.perf_counter()
            jax.block_until_ready(fn(state, hparams))
            seconds[way].append(time.perf_counter() - start)
    cond, static = (statistics.median(seconds[w]) for w in ("cond", "static"))
    print(
        f"{hardware()}; {args.preset} preset, {args.lanes} lanes, "
        f"{config.env_steps_per_chunk} env steps per lane per chunk, medians of {args.repeats}"
    )
    print(f"warm-up chunk with cond (updates computed, discarded): {cond:.2f} s")
    print(f"warm-up chunk static (no updates compiled):            {static:.2f} s")
    print(f"static is {cond / static:.1f}x faster; final states equal")
    print(
        "written to",
        write_result(
            "warmup_chunk",
            {
                "preset": args.preset,
                "lanes": args.lanes,
                "cond_s": seconds["cond"],
                "static_s": seconds["static"],
                "ratio": cond / static,
            },
        ),
    )


if __name__ == "__main__":
    main()
