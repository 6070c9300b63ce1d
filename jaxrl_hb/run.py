"""CLI: `python -m jaxrl_hb.run --algo ddpg --env hopper [--total-steps N ...]`.

Validates everything first (one-line errors, exit 2), then compiles once, trains in
chunks with a progress line, checkpoints, and finishes with plots and a greedy eval.
"""

import os
import sys
import time

from jaxrl_hb.cli import parse_config
from jaxrl_hb.config import ConfigError, RunConfig, validate


def prepare(argv=None) -> tuple[RunConfig, str]:
    """Parse and check input; no JAX work happens here."""
    from jaxrl_hb import rundir

    config = validate(parse_config(argv))
    out = config.out or rundir.default_out(config)
    rundir.check_out(out, config.force)
    return config, out


def train_run(config: RunConfig, out: str) -> dict:
    import jax
    import numpy as np

    from jaxrl_hb import checkpoint, rundir
    from jaxrl_hb.compose import build, replay_nbytes
    from jaxrl_hb.logging import JsonlWriter, Progress, chunk_record, read_jsonl
    from jaxrl_hb.plots import plot_run

    label = f"{config.algo} {config.env} seed {config.seed}"
    progress = Progress(config.total_steps, label)
    rundir.create(out, config)
    progress.say(
        f"run dir {out} | replay {replay_nbytes(config) / 2**20:.1f} MiB "
        f"({config.memory_size:,} transitions) | {config.num_envs} envs, "
        f"{config.updates_per_step} updates per vector step, device {jax.devices()[0].platform}"
    )
    parts = build(config)
    run_chunk = jax.jit(parts.trainer.run_chunk, donate_argnums=0)
    metrics_path = os.path.join(out, rundir.METRICS_FILE)
    writer = JsonlWriter(metrics_path)
    manager = checkpoint.make_manager(os.path.join(out, rundir.CHECKPOINT_DIR))

    key = jax.random.key(config.seed)
    train_key, eval_key = jax.random.split(key)
    progress.say("compiling the training chunk (first chunk includes compilation)...")
    start = time.perf_counter()
    state = jax.jit(parts.trainer.init)(train_key, parts.hparams)
    evaluate = jax.jit(parts.evaluate)
    for chunk_index in range(config.num_chunks):
        state, metrics = run_chunk(state, parts.hparams)
        record = chunk_record(jax.device_get(metrics))
        if config.eval_every and (chunk_index + 1) % config.eval_every == 0:
            returns, _ = evaluate(state.agent, jax.random.fold_in(eval_key, chunk_index))
            record["eval_return"] = float(np.mean(returns))
        record["wall_time"] = round(time.perf_counter() - start, 3)
        writer.write(record)
        progress.update(record)
        last = chunk_index == config.num_chunks - 1
        if (chunk_index + 1) % config.checkpoint_every == 0 or last:
            checkpoint.save(manager, record["env_step"], state)
    manager.wait_until_finished()
    writer.close()
    train_seconds = time.perf_counter() - start

    plot_run(read_jsonl(metrics_path), os.path.join(out, rundir.PLOTS_DIR), label)
    progress.say(f"evaluating {config.eval_episodes} greedy episodes...")
    returns, lengths = evaluate(state.agent, eval_key)
    returns, lengths = np.asarray(returns), np.asarray(lengths)
    result = {
        "env_steps": int(state.env_steps),
        "episodes": int(config.eval_episodes),
        "return_mean": float(returns.mean()),
        "return_std": float(returns.std()),
        "returns": [float(r) for r in returns],
        "lengths": [int(n) for n in lengths],
        "train_seconds": round(train_seconds, 1),
    }
    rundir.write_json(os.path.join(out, rundir.EVAL_FILE), result)
    progress.say(
        f"done in {train_seconds:.0f}s: greedy return {result['return_mean']:.1f} "
        f"+- {result['return_std']:.1f} over {config.eval_episodes} episodes -> {out}"
    )
    return result


def main(argv=None) -> int:
    try:
        config, out = prepare(argv)
    except ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    train_run(config, out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
