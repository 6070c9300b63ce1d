"""CLI: `python -m jaxrl_hb.run --algo ddpg --env hopper [--total-steps N ...]`.

Validates everything first (one-line errors, exit 2), then compiles once, trains in
chunks with a progress line, checkpoints, and finishes with plots and a greedy eval.
Ctrl-C or SIGTERM finishes the chunk in flight, checkpoints and exits 130 with the
command that resumes; `--resume DIR` continues bit-identically from the last checkpoint.
"""

import dataclasses
import os
import signal
import sys
import time

from jaxrl_hb.cli import parse_args
from jaxrl_hb.config import ConfigError, RunConfig, validate

EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130


@dataclasses.dataclass(frozen=True)
class Plan:
    config: RunConfig
    out: str
    resume: bool


MEMORY_FRACTION = 0.8  # of physical RAM that the replay may take


def check_memory(config: RunConfig) -> None:
    """Refuse a replay that cannot fit in this machine's memory, before allocating it."""
    from jaxrl_hb.compose import replay_nbytes

    needed = replay_nbytes(config)
    total = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    if needed > MEMORY_FRACTION * total:
        raise ConfigError(
            f"memory-size={config.memory_size} needs {needed / 2**30:.1f} GiB of replay, more "
            f"than {MEMORY_FRACTION:.0%} of this machine's {total / 2**30:.1f} GiB"
        )


def prepare(argv=None) -> Plan:
    """Parse and check all input; nothing is compiled, allocated or written here."""
    from jaxrl_hb import checkpoint, rundir

    config, resume_dir, overrides = parse_args(argv)
    if resume_dir is None:
        config = validate(config)
        check_memory(config)
        out = config.out or rundir.default_out(config)
        rundir.check_out(out, config.force)
        return Plan(config, out, resume=False)
    config = rundir.load_config(resume_dir)
    config = validate(dataclasses.replace(config, **overrides, out=resume_dir))
    check_memory(config)
    if checkpoint.latest_step(os.path.join(resume_dir, rundir.CHECKPOINT_DIR)) is None:
        raise ConfigError(f"resume={resume_dir!r} has no finished checkpoint to resume from")
    return Plan(config, resume_dir, resume=True)


class StopRequest:
    """Turns SIGINT/SIGTERM into a flag checked between chunks (a chunk is never cut)."""

    def __init__(self, say):
        self.signal_name = None
        self._say = say
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, self._handle)

    def _handle(self, signum, frame):
        if self.signal_name is not None:  # a second Ctrl-C: give up at once
            raise KeyboardInterrupt
        self.signal_name = signal.Signals(signum).name
        self._say(f"{self.signal_name}: finishing this chunk, then checkpointing...")


def restore_or_explain(manager, template, out: str):
    """Restore the latest checkpoint into `template`'s structure, or raise a one-line error."""
    from jaxrl_hb import checkpoint

    try:
        return checkpoint.restore(manager, template)
    except Exception as err:  # orbax raises many types for corrupt or mismatched files
        text = str(err).strip()
        first_line = text.splitlines()[0] if text else ""
        raise ConfigError(
            f"resume={out!r}: checkpoint {manager.latest_step()} cannot be restored "
            f"into this config ({type(err).__name__}: {first_line[:200]})"
        ) from None


def train_run(plan: Plan) -> int:
    import jax
    import numpy as np

    from jaxrl_hb import checkpoint, rundir
    from jaxrl_hb.compose import build, replay_nbytes
    from jaxrl_hb.logging import JsonlWriter, Progress, chunk_record, read_jsonl
    from jaxrl_hb.plots import plot_run

    config, out = plan.config, plan.out
    label = f"{config.algo} {config.env} seed {config.seed}"
    progress = Progress(config.total_steps, label)
    parts = build(config)
    run_chunk = jax.jit(parts.trainer.run_chunk, donate_argnums=0)
    evaluate = jax.jit(parts.evaluate)
    train_key, eval_key = jax.random.split(jax.random.key(config.seed))
    state = jax.jit(parts.trainer.init)(train_key, parts.hparams)
    first_chunk, elapsed_before = 0, 0.0
    if plan.resume:
        # Restore before touching the run directory: a bad checkpoint changes nothing.
        manager = checkpoint.make_manager(os.path.join(out, rundir.CHECKPOINT_DIR))
        state = restore_or_explain(manager, state, out)
        step = int(state.env_steps)
        kept = rundir.truncate_metrics(out, step)
        first_chunk = step // (config.steps_per_chunk * config.num_envs)
        elapsed_before = kept[-1]["wall_time"] if kept else 0.0
        rundir.save_config(out, config)  # may carry an extended --total-steps
    else:
        rundir.create(out, config)
        manager = checkpoint.make_manager(os.path.join(out, rundir.CHECKPOINT_DIR))
    progress.say(
        f"run dir {out} | replay {replay_nbytes(config) / 2**20:.1f} MiB "
        f"({config.memory_size:,} transitions) | {config.num_envs} envs, "
        f"{config.updates_per_step} updates per vector step, device {jax.devices()[0].platform}"
    )
    if plan.resume:
        progress.say(f"resumed from the checkpoint at env step {int(state.env_steps):,}")

    writer = JsonlWriter(os.path.join(out, rundir.METRICS_FILE))
    stop = StopRequest(progress.say)
    progress.say("compiling the training chunk (first chunk includes compilation)...")
    start = time.perf_counter() - elapsed_before
    for chunk_index in range(first_chunk, config.num_chunks):
        state, metrics = run_chunk(state, parts.hparams)
        record = chunk_record(jax.device_get(metrics))
        if config.eval_every and (chunk_index + 1) % config.eval_every == 0:
            returns, _ = evaluate(state.agent, jax.random.fold_in(eval_key, chunk_index))
            record["eval_return"] = float(np.mean(returns))
        record["wall_time"] = round(time.perf_counter() - start, 3)
        writer.write(record)
        progress.update(record)
        last = chunk_index == config.num_chunks - 1
        if (chunk_index + 1) % config.checkpoint_every == 0 or last or stop.signal_name:
            checkpoint.save(manager, record["env_step"], state)
        if stop.signal_name and not last:
            manager.wait_until_finished()
            writer.close()
            plot_run(read_jsonl(writer.path), os.path.join(out, rundir.PLOTS_DIR), label)
            progress.say(
                f"stopped at env step {record['env_step']:,}; checkpoint saved. Resume with: "
                f"python -m jaxrl_hb.run --resume {out}"
            )
            return EXIT_INTERRUPTED
    manager.wait_until_finished()
    writer.close()
    train_seconds = time.perf_counter() - start

    plot_run(read_jsonl(writer.path), os.path.join(out, rundir.PLOTS_DIR), label)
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
    return 0


def main(argv=None) -> int:
    try:
        return train_run(prepare(argv))
    except ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT


if __name__ == "__main__":
    sys.exit(main())
