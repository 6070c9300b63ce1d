"""CLI: `python -m jaxrl_hb.run --algo ddpg --env hopper [--total-steps N ...]`.

Validates everything first (one-line errors, exit 2), then compiles once, trains in
chunks with a progress line, checkpoints, and finishes with plots and a greedy eval.
Ctrl-C or SIGTERM finishes the chunk in flight, checkpoints and exits 130 with the
command that resumes; `--resume DIR` continues bit-identically from the last checkpoint.
"""

import dataclasses
import functools
import os
import signal
import sys
import time

from jaxrl_hb.cli import parse_args
from jaxrl_hb.config import ConfigError, RunConfig, allocation, validate, validate_sweep

EXIT_BAD_INPUT = 2
EXIT_NON_FINITE = 3
EXIT_INTERRUPTED = 130
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


@dataclasses.dataclass(frozen=True)
class Plan:
    config: RunConfig  # as given (scalars plus the sweep spec); saved as config.json
    out: str
    resume: bool
    lanes: tuple  # one scalar RunConfig per vmapped lane (a single run is one lane)
    memory: dict  # bytes the run's state will take, by part (`check_memory`)


MEMORY_FRACTION = 0.8  # of the memory that holds the run's state (RAM on CPU)


def memory_limit() -> tuple[int, str]:
    """(bytes, what they are) that the run's state may take on the default device."""
    import jax

    device = jax.devices()[0]
    stats = device.memory_stats() if device.platform != "cpu" else None
    if stats and "bytes_limit" in stats:
        return int(MEMORY_FRACTION * stats["bytes_limit"]), f"{device.device_kind} memory"
    total = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    return int(MEMORY_FRACTION * total), "this machine's RAM"


def check_memory(config: RunConfig, num_lanes: int) -> dict[str, int]:
    """Refuse a run whose replay, agent and env state cannot fit, before allocating any.

    Returns the estimate by part (bytes) for the start-of-run report.
    """
    from jaxrl_hb.compose import memory_estimate

    estimate = memory_estimate(allocation(config), num_lanes)
    needed = sum(estimate.values())
    limit, where = memory_limit()
    if needed > limit:
        shared = allocation(config)
        # Name the setting behind the largest part: that is the one to lower.
        culprit = {
            "replay": f"memory-size={shared.memory_size}",
            "agent": f"actor-hidden={shared.actor_hidden}, critic-hidden={shared.critic_hidden}",
            "env": f"num-envs={shared.num_envs}",
        }[max(estimate, key=estimate.get)]
        lanes_text = f" for {num_lanes} lanes" if num_lanes > 1 else ""
        parts = ", ".join(f"{name} {size / 2**30:.2f}" for name, size in estimate.items())
        raise ConfigError(
            f"{culprit}: the run needs {needed / 2**30:.1f} GiB{lanes_text} ({parts} GiB), "
            f"more than {limit / 2**30:.1f} GiB ({MEMORY_FRACTION:.0%} of {where})"
        )
    return estimate


def prepare(argv=None) -> Plan:
    """Parse and check all input; nothing is compiled, allocated or written here."""
    from jaxrl_hb import checkpoint, rundir

    config, resume_dir, overrides = parse_args(argv)
    if resume_dir is not None:
        config = rundir.load_config(resume_dir)
    if config.distributed:
        start_distributed(config)  # before any JAX use: the memory check counts devices
    if resume_dir is None:
        lanes = validate_sweep(validate(config))
        memory = check_memory(config, len(lanes))
        out = config.out or rundir.default_out(config)
        rundir.check_out(out, config.force)
        return Plan(config, out, resume=False, lanes=tuple(lanes), memory=memory)
    config = validate(dataclasses.replace(config, **overrides, out=resume_dir))
    lanes = validate_sweep(config)
    memory = check_memory(config, len(lanes))
    if checkpoint.latest_step(os.path.join(resume_dir, rundir.CHECKPOINT_DIR)) is None:
        raise ConfigError(f"resume={resume_dir!r} has no finished checkpoint to resume from")
    return Plan(config, resume_dir, resume=True, lanes=tuple(lanes), memory=memory)


class NonFiniteError(RuntimeError):
    """Training produced NaN/inf; the message names the metric and the step."""


class StopRequest:
    """Turns SIGINT/SIGTERM into a flag checked between chunks (a chunk is never cut)."""

    def __init__(self, say):
        self.signal_name = None
        self._say = say
        for sig in STOP_SIGNALS:
            signal.signal(sig, self._handle)

    def _handle(self, signum, frame):
        if self.signal_name is not None:  # a second Ctrl-C: give up at once
            raise KeyboardInterrupt
        self.signal_name = signal.Signals(signum).name
        self._say(f"{self.signal_name}: finishing this chunk, then checkpointing...")


def first_non_finite(metrics, agent_state, num_lanes: int) -> str | None:
    """Name the first lane metric (or parameter tree) that is NaN or infinite, else None.

    metrics: host copy of ChunkMetrics with [lanes] leaves; agent_state: device pytree.
    """
    import jax
    import jax.numpy as jnp
    import numpy as np

    for lane in range(num_lanes):
        if int(metrics.updates[lane]) > 0:
            for name, values in metrics.agent.items():
                if not np.isfinite(values[lane]):
                    return f"{name} (lane {lane})"
    floats = [x for x in jax.tree.leaves(agent_state) if jnp.issubdtype(x.dtype, jnp.floating)]
    if not bool(_all_finite()(floats)):
        return "the agent's parameters"
    return None


@functools.cache
def _all_finite():
    """One jitted check (compiled once per run), built lazily so `prepare` stays jax-free."""
    import jax
    import jax.numpy as jnp

    return jax.jit(lambda xs: jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in xs])))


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


def record_video(policy, host, agent_state, eval_keys, out: str, env_step: int) -> str:
    """A greedy episode of lane 0 as videos/step_<env_step>.mp4 (by the leader); its path.

    The agent state is fetched first (every process takes part), so the leader films
    from its own copy while the others go on.
    """
    from jaxrl_hb import rundir
    from jaxrl_hb.video import write_mp4

    agent_state = host.fetch(agent_state)
    path = os.path.join(out, rundir.VIDEOS_DIR, f"step_{env_step}.mp4")
    if host.leader:
        video = policy.record(agent_state, 0, eval_keys[0])
        write_mp4(video.frames, path, video.fps)
    return path


def start_distributed(config: RunConfig) -> None:
    """Join the other hosts (`distributed.py`), after the checks that need no JAX."""
    from jaxrl_hb import distributed

    validate(config)  # e.g. --algo dqn cannot be distributed: say so before connecting
    distributed.start()


def train_run(plan: Plan) -> int:
    import jax
    import numpy as np

    from jaxrl_hb import checkpoint, rundir
    from jaxrl_hb.aggregate import aggregate_run
    from jaxrl_hb.compose import build_runtime, lane_keys, stack_lanes
    from jaxrl_hb.config import lane_values
    from jaxrl_hb.distributed import Host
    from jaxrl_hb.logging import MetricsWriter, Progress, chunk_record, lane_mean, read_jsonl
    from jaxrl_hb.plots import plot_run

    config, out, lanes = plan.config, plan.out, plan.lanes
    shared = allocation(config)  # static settings every lane shares
    label = f"{config.algo} {config.env} " + (
        f"seed {config.seed}" if len(lanes) == 1 else f"{len(lanes)} lanes"
    )
    host = Host.current()  # one process: leader, fetch = device_get, no barriers
    progress = Progress(config.total_steps, label, quiet=not host.leader)
    runtime = build_runtime(shared, list(lanes))
    # Every lane is one slice of a vmap; a single run is a sweep of one lane.
    hparams = stack_lanes(list(lanes))
    train_keys, eval_keys = lane_keys(list(lanes))
    run_chunk, evaluate = runtime.run_chunk, runtime.policy.evaluate
    state = runtime.init(train_keys, hparams)
    first_chunk, elapsed_before = 0, 0.0
    if plan.resume:
        # Restore before touching the run directory: a bad checkpoint changes nothing.
        manager = checkpoint.make_manager(os.path.join(out, rundir.CHECKPOINT_DIR))
        state = runtime.reattach(restore_or_explain(manager, state, out))
        step = int(host.fetch(state.env_steps)[0])
        first_chunk = step // config.env_steps_per_chunk
        if host.leader:
            kept = rundir.truncate_metrics(out, step)
            elapsed_before = kept[-1]["wall_time"] if kept else 0.0
            rundir.save_config(out, config)  # may carry an extended --total-steps
    else:
        host.barrier("every host checked the run directory")  # before the leader fills it
        if host.leader:
            rundir.create(out, config)
        host.barrier("run directory created")
        manager = checkpoint.make_manager(os.path.join(out, rundir.CHECKPOINT_DIR))
    memory = plan.memory
    progress.say(
        f"run dir {out} | replay {memory['replay'] / 2**20:.1f} MiB "
        f"({len(lanes)} x {shared.memory_size:,} transitions), agents "
        f"{memory['agent'] / 2**20:.1f} MiB, envs {memory['env'] / 2**20:.1f} MiB | "
        f"{runtime.description} | device {jax.devices()[0].platform}"
    )
    if len(lanes) > 1:
        for index, lane in enumerate(lanes):
            progress.say(f"lane {index}: {lane_values(lane, config)}")
    if plan.resume:
        progress.say(
            f"resumed from the checkpoint at env step {first_chunk * config.env_steps_per_chunk:,}"
        )

    writer = MetricsWriter(
        os.path.join(out, rundir.METRICS_FILE),
        os.path.join(out, rundir.TENSORBOARD_DIR),
        enabled=host.leader,
    )
    stop = StopRequest(progress.say)
    progress.say("compiling the training chunk (first chunk includes compilation)...")
    start = time.perf_counter() - elapsed_before
    for chunk_index in range(first_chunk, config.num_chunks):
        state, metrics = run_chunk(state, hparams)
        metrics = host.fetch(metrics)
        bad = first_non_finite(metrics, state.agent, len(lanes))
        if bad is not None:
            # Nothing of this chunk is saved: the checkpoints on disk are all good ones.
            manager.wait_until_finished()
            writer.close()
            kept = manager.latest_step()
            runtime.close()
            raise NonFiniteError(
                f"non-finite {bad} in the chunk ending at env step "
                f"{int(metrics.env_steps[0]):,}; stopped. The last good checkpoint "
                + (f"(env step {kept:,}) is kept" if kept is not None else "does not exist yet")
                + f" in {out}; lower the learning rates and start again"
            )
        records = [
            chunk_record(jax.tree.map(lambda x, i=i: x[i], metrics)) for i in range(len(lanes))
        ]
        if config.eval_every and (chunk_index + 1) % config.eval_every == 0:
            chunk_keys = jax.vmap(jax.random.fold_in, (0, None))(eval_keys, chunk_index)
            returns, _ = host.fetch(evaluate(state.agent, chunk_keys))
            for record, lane_returns in zip(records, returns, strict=True):
                record["eval_return"] = float(np.mean(lane_returns))
        if config.video_every and (chunk_index + 1) % config.video_every == 0:
            record_video(runtime.policy, host, state.agent, eval_keys, out, records[0]["env_step"])
        wall_time = round(time.perf_counter() - start, 3)
        for index, record in enumerate(records):
            if len(lanes) > 1:
                record.update(lane=index, **lane_values(lanes[index], config))
            record["wall_time"] = wall_time
            writer.write(record)
        progress.update(lane_mean(records))
        last = chunk_index == config.num_chunks - 1
        stopping = host.agree(stop.signal_name is not None)  # a signal to any host stops all
        if (chunk_index + 1) % config.checkpoint_every == 0 or last or stopping:
            checkpoint.save(manager, records[0]["env_step"], state)
        if stopping and not last:
            manager.wait_until_finished()
            writer.close()
            if host.leader:
                plot_run(read_jsonl(writer.path), os.path.join(out, rundir.PLOTS_DIR), label)
            progress.say(
                f"stopped at env step {records[0]['env_step']:,}; checkpoint saved. "
                f"Resume with: python -m jaxrl_hb.run --resume {out}"
            )
            runtime.close()
            return EXIT_INTERRUPTED
    manager.wait_until_finished()
    writer.close()
    train_seconds = time.perf_counter() - start
    final_step = int(host.fetch(state.env_steps)[0])

    if host.leader:
        plot_run(read_jsonl(writer.path), os.path.join(out, rundir.PLOTS_DIR), label)
    if config.video_every:
        path = record_video(runtime.policy, host, state.agent, eval_keys, out, final_step)
        progress.say(f"video of lane 0 -> {path}")
    progress.say(f"evaluating {config.eval_episodes} greedy episodes per lane...")
    returns, lengths = host.fetch(evaluate(state.agent, eval_keys))  # [lanes, episodes]
    per_lane = [
        {
            **lane_values(lane, config),
            "return_mean": float(r.mean()),
            "return_std": float(r.std()),
            "returns": [float(x) for x in r],
            "lengths": [int(n) for n in n_steps],
        }
        for lane, r, n_steps in zip(lanes, returns, lengths, strict=True)
    ]
    result = {
        "env_steps": final_step,
        "episodes": int(config.eval_episodes),
        "return_mean": float(returns.mean()),
        "return_std": float(returns.std()),
        "returns": per_lane[0]["returns"] if len(lanes) == 1 else None,
        "lengths": per_lane[0]["lengths"] if len(lanes) == 1 else None,
        "lanes": per_lane,
        "train_seconds": round(train_seconds, 1),
    }
    runtime.close()
    if not host.leader:
        return 0
    rundir.write_json(os.path.join(out, rundir.EVAL_FILE), result)
    if len(lanes) > 1:
        # Sweeps and multi-seed runs: per-value means with bootstrap intervals.
        summary = aggregate_run(out)
        for line in summary["table"].splitlines():
            progress.say(line)
    progress.say(
        f"done in {train_seconds:.0f}s: greedy return {result['return_mean']:.1f} "
        f"+- {result['return_std']:.1f} over {config.eval_episodes} episodes"
        + (f" x {len(lanes)} lanes" if len(lanes) > 1 else "")
        + f" -> {out}"
    )
    return 0


def main(argv=None) -> int:
    # Handlers installed by a run are undone afterwards, for callers that run in-process.
    previous = {sig: signal.getsignal(sig) for sig in STOP_SIGNALS}
    try:
        return train_run(prepare(argv))
    except ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except NonFiniteError as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_NON_FINITE
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


if __name__ == "__main__":
    sys.exit(main())
