"""CLI: `python -m jaxrl_hb.run --algo ddpg --env hopper [--total-steps N ...]`.

Validates everything first (one-line errors, exit 2), then compiles once, trains in
chunks with a progress line, checkpoints, and finishes with plots and a greedy eval.
Ctrl-C or SIGTERM finishes the chunk in flight, checkpoints and exits 130 with the
command that resumes; `--resume DIR` continues bit-identically from the last checkpoint.
"""

import dataclasses
import errno
import functools
import logging
import os
import signal
import sys
import time

from jaxrl_hb.core.errors import EXIT_BAD_INPUT
from jaxrl_hb.launch.cli import parse_run
from jaxrl_hb.launch.config import (
    ConfigError,
    RunConfig,
    allocation,
    load_run_config,
    reject,
    save_run_config,
    to_json_dict,
    validate,
    validate_sweep,
)
from jaxrl_hb.launch.preflight import check_memory

EXIT_NON_FINITE = 3
EXIT_WRITE_FAILED = 4  # a checkpoint or metrics write failed (full disk, I/O error)
EXIT_INTERRUPTED = 130
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


@dataclasses.dataclass(frozen=True)
class Plan:
    config: RunConfig  # as given (scalars plus the sweep spec); saved as config.json
    out: str
    resume: bool
    lanes: tuple  # one scalar RunConfig per vmapped lane (a single run is one lane)
    memory: dict  # bytes the run's state will take, by part (`check_memory`)
    wandb: str | None = None  # W&B project the metrics also stream to (`store.tracking`)


def prepare(argv=None) -> Plan:
    """Parse and check all input; nothing is compiled, allocated or written here."""
    from jaxrl_hb.store import checkpoint, rundir

    config, resume_dir, overrides, wandb = parse_run(argv)
    if wandb is not None:
        check_tracking(wandb)
    if resume_dir is not None:
        config = load_run_config(resume_dir)
    if config.distributed:
        start_distributed(config)  # before any JAX use: the memory check counts devices
    if resume_dir is None:
        return plan_new_run(config, wandb)
    config = validate(dataclasses.replace(config, **overrides, out=resume_dir))
    lanes = validate_sweep(config)
    check_hosts(config, len(lanes))
    memory = check_memory(config, len(lanes))
    latest = checkpoint.latest_step(os.path.join(resume_dir, rundir.CHECKPOINT_DIR))
    if latest is None:
        raise ConfigError(f"resume={resume_dir!r} has no finished checkpoint to resume from")
    if config.total_steps < latest:  # it would rewrite config.json and eval.json shorter
        reject(
            config,
            "total_steps",
            f">= {latest:,}, the env step of {resume_dir}'s latest checkpoint",
        )
    check_run_dir(resume_dir, "resume", memory)
    return Plan(config, resume_dir, resume=True, lanes=tuple(lanes), memory=memory, wandb=wandb)


def check_tracking(project: str) -> None:
    """--wandb's project is a W&B name and wandb is installed, else a one-line error
    (before anything is compiled); imported only when asked for."""
    from jaxrl_hb.store import tracking

    tracking.check_project(project)


def plan_new_run(config: RunConfig, wandb: str | None = None) -> Plan:
    """Check a new run's config, memory and directory (and the --wandb project, with
    wandb installed); nothing is compiled or written."""
    from jaxrl_hb.store import rundir

    if wandb is not None:
        check_tracking(wandb)
    lanes = validate_sweep(validate(config))
    check_hosts(config, len(lanes))
    memory = check_memory(config, len(lanes))
    out = config.out or rundir.default_out(config)
    rundir.check_out(out, config.force)
    check_run_dir(out, "out", memory)
    return Plan(config, out, resume=False, lanes=tuple(lanes), memory=memory, wandb=wandb)


def check_run_dir(path: str, flag: str, memory: dict) -> None:
    """The run directory can be written, no live run holds it, and its filesystem has room
    for the checkpoints of a full replay (the memory estimate: the state a checkpoint holds)."""
    from jaxrl_hb.store import checkpoint, rundir
    from jaxrl_hb.store import lock as runlock

    rundir.check_writable(path, flag)
    runlock.refuse_if_live(path, flag)
    rundir.check_disk(path, sum(memory.values()), checkpoint.KEPT, flag)


class WriteFailure(RuntimeError):
    """A checkpoint or metrics write failed; the message says what, where and what is kept."""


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
    from jaxrl_hb.store import checkpoint

    try:
        return checkpoint.restore(manager, template)
    except Exception as err:  # orbax raises many types for corrupt or mismatched files
        raise ConfigError(
            f"resume={out!r}: checkpoint {manager.latest_step()} cannot be restored "
            f"into this config ({checkpoint.describe_error(err)})"
        ) from None


def record_video(opened, env_step: int) -> str:
    """A greedy episode of lane 0 as videos/step_<env_step>.mp4 (by the leader); its path.

    The agent state is fetched first (every process takes part), so the leader films
    from its own copy while the others go on.
    """
    from jaxrl_hb.store import rundir
    from jaxrl_hb.store.video import write_mp4

    agent_state = opened.host.fetch(opened.state.agent)
    path = os.path.join(opened.plan.out, rundir.VIDEOS_DIR, f"step_{env_step}.mp4")
    if opened.host.leader:
        video = opened.runtime.policy.record(agent_state, 0, opened.eval_keys[0])
        write_mp4(video.frames, path, video.fps)
    return path


def start_distributed(config: RunConfig) -> None:
    """Join the other hosts (`distributed.py`), after the checks that need no JAX."""
    from jaxrl_hb.launch import distributed

    validate(config)  # a bad flag is said before connecting (and waiting for peers)
    distributed.start()


def check_hosts(config: RunConfig, num_lanes: int) -> None:
    """A --distributed run's lanes split evenly over its processes (known once joined)."""
    if config.distributed:
        from jaxrl_hb.launch import distributed

        distributed.check_lane_split(num_lanes)


@dataclasses.dataclass
class OpenRun:
    """An open run: what `open_run` built, `run_chunks` advances and `finish` closes."""

    plan: Plan
    shared: RunConfig  # the static settings every lane shares (replay at the largest size)
    label: str
    host: object  # distributed.Host
    progress: object  # logging.Progress
    runtime: object  # algos.base.Runtime
    hparams: object  # [lanes] leaves
    eval_keys: object  # [lanes]
    state: object  # the laned training state
    manager: object  # orbax CheckpointManager
    writer: object  # logging.MetricsWriter
    first_chunk: int
    start: float  # perf_counter origin of wall_time (earlier legs of a resumed run included)
    lock: object = None  # runlock.RunLock held by the leader
    pending: int | None = None  # env step of the last checkpoint started (maybe in flight)
    failed: bool = False  # a write failed (`write_failure`): the run is stopping


def run_label(config: RunConfig, num_lanes: int) -> str:
    return f"{config.algo} {config.env} " + (
        f"seed {config.seed}" if num_lanes == 1 else f"{num_lanes} lanes"
    )


def take_lock(out: str, host, progress):
    """The run directory's lock (leader only), saying so when a killed run's is taken over."""
    from jaxrl_hb.store import lock as runlock

    lock = runlock.RunLock(out) if host.leader else None
    if lock is not None and lock.stale:
        progress.say(
            f"took over {runlock.LOCK_FILE} left by pid {lock.stale.get('pid')} on "
            f"{lock.stale.get('host')} (that run was killed)"
        )
    return lock


def start_state(plan: Plan, runtime, host, train_keys, hparams):
    """(state, checkpoint manager, first chunk, wall time of earlier legs): a fresh state in
    a new run directory, or the latest checkpoint's, with metrics.jsonl cut back to it."""
    from jaxrl_hb.store import checkpoint, rundir

    config, out = plan.config, plan.out
    state = runtime.init(train_keys, hparams)
    manager_dir = os.path.join(out, rundir.CHECKPOINT_DIR)
    if not plan.resume:
        if host.leader:
            rundir.create(out, to_json_dict(config))
        host.barrier("run directory created")
        return state, checkpoint.make_manager(manager_dir), 0, 0.0
    # Restore before touching the run directory: a bad checkpoint changes nothing.
    manager = checkpoint.make_manager(manager_dir)
    state = runtime.reattach(restore_or_explain(manager, state, out))
    step = int(host.fetch(state.env_steps)[0])
    elapsed_before = 0.0
    if host.leader:
        kept = rundir.truncate_metrics(out, step)
        elapsed_before = kept[-1]["wall_time"] if kept else 0.0
        save_run_config(out, config)  # may carry an extended --total-steps
    return state, manager, step // config.env_steps_per_chunk, elapsed_before


def open_run(plan: Plan) -> OpenRun:
    """Take the run directory's lock, build the runtime and the state (fresh, or restored
    from the run's checkpoint) and report the run's shape; nothing has trained yet."""
    from jaxrl_hb.algos import ALGOS
    from jaxrl_hb.launch.config import lane_keys, stack_lanes
    from jaxrl_hb.launch.distributed import Host
    from jaxrl_hb.store import rundir
    from jaxrl_hb.store.writers import MetricsWriter, Progress

    config, out, lanes = plan.config, plan.out, list(plan.lanes)
    shared = allocation(config)
    label = run_label(config, len(lanes))
    host = Host.current()  # one process: leader, fetch = device_get, no barriers
    total = config.num_chunks * config.env_steps_per_chunk
    progress = Progress(total, label, quiet=not host.leader)
    # Every host checks the run directory (no live run, `check_run_dir`) before the leader's
    # lock makes it or, resuming, takes it: else a late host sees that lock as a live run.
    host.barrier("every host checked the run directory")
    lock = take_lock(out, host, progress)  # before anything in the directory is touched
    runtime = tracker = None
    try:
        tracker = open_tracking(plan, host)  # first: a W&B that cannot start costs nothing
        runtime = ALGOS[config.algo].build_runtime(shared, lanes)
        # Every lane is one slice of a vmap; a single run is a sweep of one lane.
        hparams = stack_lanes(lanes)
        train_keys, eval_keys = lane_keys(lanes)
        state, manager, first_chunk, elapsed = start_state(plan, runtime, host, train_keys, hparams)
    except BaseException:
        if tracker is not None:
            tracker.close()
        if runtime is not None:
            runtime.close()
        if lock is not None:
            lock.release()
        raise
    writer = MetricsWriter(
        os.path.join(out, rundir.METRICS_FILE),
        os.path.join(out, rundir.TENSORBOARD_DIR),
        enabled=host.leader,
        extra=[tracker] if tracker is not None else [],
    )
    opened = OpenRun(
        plan, shared, label, host, progress, runtime, hparams, eval_keys, state, manager,
        writer, first_chunk, time.perf_counter() - elapsed, lock,
    )  # fmt: skip
    report_start(opened)
    if tracker is not None:
        progress.say(f"metrics also to {tracker.description}")
    return opened


def open_tracking(plan: Plan, host):
    """The W&B sink of the run's lanes (`store.tracking.WandbWriter`) when --wandb was
    given, by the leader only; else None."""
    if plan.wandb is None or not host.leader:
        return None
    from jaxrl_hb.launch.config import to_json_dict
    from jaxrl_hb.store.tracking import WandbWriter

    return WandbWriter(plan.wandb, plan.out, [to_json_dict(lane) for lane in plan.lanes])


def report_start(opened: OpenRun) -> None:
    """The start-of-run lines: directory, memory, runtime, lanes, step rounding, the
    intervals in chunks, resume."""
    import jax

    from jaxrl_hb.launch.config import lane_values, schedule_line

    plan, say = opened.plan, opened.progress.say
    config, memory, lanes = plan.config, plan.memory, plan.lanes
    say(
        f"run dir {plan.out} | replay {memory['replay'] / 2**20:.1f} MiB "
        f"({len(lanes)} x {opened.shared.memory_size:,} transitions), agents "
        f"{memory['agent'] / 2**20:.1f} MiB, envs {memory['env'] / 2**20:.1f} MiB | "
        f"{opened.runtime.description} | device {jax.devices()[0].platform}"
    )
    if len(lanes) > 1:
        for index, lane in enumerate(lanes):
            say(f"lane {index}: {lane_values(lane, config)}")
    chunk = config.env_steps_per_chunk
    if config.total_steps % chunk:
        say(
            f"total-steps {config.total_steps:,} rounded up to whole chunks of {chunk:,} env "
            f"steps: the run ends at {config.num_chunks * chunk:,}"
        )
    say(schedule_line(config))
    if plan.resume:
        say(f"resumed from the checkpoint at env step {opened.first_chunk * chunk:,}")


def chunk_records(opened: OpenRun, chunk_index: int, metrics) -> list[dict]:
    """One metrics.jsonl record per lane for the chunk just run, with the periodic greedy
    eval where it is due."""
    import jax
    import numpy as np

    from jaxrl_hb.launch.config import lane_values
    from jaxrl_hb.store.writers import chunk_record

    config, lanes = opened.plan.config, opened.plan.lanes
    records = [chunk_record(jax.tree.map(lambda x, i=i: x[i], metrics)) for i in range(len(lanes))]
    if config.due("eval_every", chunk_index):
        chunk_keys = jax.vmap(jax.random.fold_in, (0, None))(opened.eval_keys, chunk_index)
        policy, agent_state = opened.runtime.policy, opened.state.agent
        players = {"eval_return": agent_state}
        if policy.agent.without_average is not None:  # the same games, by the trained actor
            players["eval_return_actor"] = policy.agent.without_average(agent_state)
        for key, player in players.items():
            returns, _ = opened.host.fetch(policy.evaluate(player, chunk_keys))
            for record, lane_returns in zip(records, returns, strict=True):
                record[key] = float(np.mean(lane_returns))
    wall_time = round(time.perf_counter() - opened.start, 3)
    for index, record in enumerate(records):
        if len(lanes) > 1:
            record.update(lane=index, **lane_values(lanes[index], config))
        record["wall_time"] = wall_time
    return records


def run_chunks(opened: OpenRun) -> int | None:
    """Train chunk by chunk to the end: None when done, EXIT_INTERRUPTED after a signal
    (checkpoint saved); a non-finite chunk raises NonFiniteError, saving nothing of it."""
    from jaxrl_hb.store.writers import lane_mean

    config, out, host = opened.plan.config, opened.plan.out, opened.host
    stop = StopRequest(opened.progress.say)
    opened.progress.say("compiling the training chunk (first chunk includes compilation)...")
    for chunk_index in range(opened.first_chunk, config.num_chunks):
        opened.state, metrics = opened.runtime.run_chunk(opened.state, opened.hparams)
        metrics = host.fetch(metrics)
        bad = first_non_finite(metrics, opened.state.agent, len(opened.plan.lanes))
        if bad is not None:
            wait_for_checkpoint(opened)
            kept = opened.manager.latest_step()
            raise NonFiniteError(
                f"non-finite {bad} in the chunk ending at env step "
                f"{int(metrics.env_steps[0]):,}; stopped. The last good checkpoint "
                + (f"(env step {kept:,}) is kept" if kept is not None else "does not exist yet")
                + f" in {out}; lower the learning rates and start again"
            )
        # The checkpoint started after the previous chunk had this chunk's training to
        # finish in the background; settle it before anything of this chunk is written,
        # so a failed save stops the run at that save (nothing later is logged).
        settle_checkpoint(opened)
        records = chunk_records(opened, chunk_index, metrics)
        step = records[0]["env_step"]
        if config.due("video_every", chunk_index):
            warn_on_failure(opened, "the video", record_video, opened, step)
        write_records(opened, records, step)
        opened.progress.update(lane_mean(records))
        last = chunk_index == config.num_chunks - 1
        stopping = host.agree(stop.signal_name is not None)  # a signal to any host stops all
        if config.due("checkpoint_every", chunk_index) or last or stopping:
            save_checkpoint(opened, step)
        if stopping and not last:
            opened.progress.say(
                f"stopped at env step {step:,}; checkpoint saved. "
                f"Resume with: python -m jaxrl_hb.run --resume {out}"
            )
            return EXIT_INTERRUPTED
    opened.progress.finish()
    return None


def write_failure(opened: OpenRun, what: str, err: Exception) -> "WriteFailure":
    """Stop cleanly after a failed write: the failed save settled, the partial checkpoint
    removed, metrics.jsonl cut back to the last good checkpoint (so `--resume` continues
    exactly); returns the one-line error naming what failed and what is kept."""
    from jaxrl_hb.store import checkpoint, rundir

    out = opened.plan.out
    # The manager is not closed: closing it shuts orbax's event loop while tensorstore
    # still calls back into it, which prints a traceback per callback. Waiting settles
    # the failed save; the process then exits without collecting it (run.py __main__).
    opened.failed = True
    for settle in (opened.manager.wait_until_finished, opened.writer.close):
        try:
            settle()
        except Exception:  # the same fault again; the run is stopping either way
            pass
    checkpoints = os.path.join(out, rundir.CHECKPOINT_DIR)
    checkpoint.remove_partial(checkpoints)
    kept = checkpoint.latest_step(checkpoints)
    try:
        rundir.truncate_metrics(out, kept if kept is not None else -1)
        cut = " and metrics.jsonl is cut back to it"
    except OSError:
        cut = ""
    reason = os_reason(err)
    kept_text = (
        f"the last good checkpoint (env step {kept:,}) is kept{cut}; "
        f"free space and resume with: python -m jaxrl_hb.run --resume {out}"
        if kept is not None
        else "no checkpoint was written yet; free space and start the run again"
    )
    return WriteFailure(f"writing {what} failed ({reason}); {kept_text}")


# The OS errors a write can end with; orbax wraps them in long tensorstore messages.
WRITE_ERRORS = (errno.ENOSPC, errno.EDQUOT, errno.EIO, errno.EACCES, errno.EPERM, errno.EROFS)


def os_reason(err: Exception) -> str:
    """The OS's words for why a write failed ("No space left on device"), found in the
    exception or in the message orbax wrapped it in; else the message's first line."""
    if isinstance(err, OSError) and err.strerror:
        return err.strerror
    text = str(err)
    for code in WRITE_ERRORS:
        if os.strerror(code) in text:
            return os.strerror(code)
    from jaxrl_hb.store import checkpoint

    return checkpoint.describe_error(err)


def write_records(opened: OpenRun, records: list[dict], step: int) -> None:
    try:
        for record in records:
            opened.writer.write(record)
    except OSError as err:
        raise write_failure(opened, f"metrics at env step {step:,}", err) from None


def wait_for_checkpoint(opened: OpenRun) -> None:
    """Block until the checkpoint in flight is on disk; its failure stops the run."""
    try:
        opened.manager.wait_until_finished()
    except Exception as err:  # orbax raises many types (ENOSPC arrives wrapped)
        step = f" at env step {opened.pending:,}" if opened.pending is not None else ""
        raise write_failure(opened, f"the checkpoint{step}", err) from None


def settle_checkpoint(opened: OpenRun) -> None:
    """Wait for the checkpoint in flight, if any; its failure stops the run."""
    if opened.pending is not None:
        wait_for_checkpoint(opened)
        opened.pending = None


def save_checkpoint(opened: OpenRun, step: int) -> None:
    """Start an (async) checkpoint of the whole state at `step`, once the previous one is
    known to be on disk, so a failure is reported with the step that failed."""
    from jaxrl_hb.store import checkpoint

    if opened.pending is not None:
        wait_for_checkpoint(opened)
    try:
        checkpoint.save(opened.manager, step, opened.state)
    except Exception as err:
        raise write_failure(opened, f"the checkpoint at env step {step:,}", err) from None
    opened.pending = step


def warn_on_failure(opened: OpenRun, what: str, fn, *args):
    """fn(*args), or a one-line warning if it fails: plots and videos never end a run."""
    try:
        return fn(*args)
    except Exception as err:
        opened.progress.say(f"warning: {what} failed ({type(err).__name__}: {err}); going on")
        return None


def close_writers(opened: OpenRun) -> None:
    """Wait for checkpoints in flight, close metrics, and redraw the run's plots."""
    from jaxrl_hb.analysis.plots import plot_run
    from jaxrl_hb.store import rundir
    from jaxrl_hb.store.metrics import read_metrics

    wait_for_checkpoint(opened)
    opened.writer.close()
    if opened.host.leader and os.path.exists(opened.writer.path):
        plots = os.path.join(opened.plan.out, rundir.PLOTS_DIR)
        records = read_metrics(opened.writer.path)
        warn_on_failure(opened, "drawing the plots", plot_run, records, plots, opened.label)


def finish(opened: OpenRun) -> int:
    """After the last chunk: the final video and greedy evaluation, eval.json, summaries."""
    from jaxrl_hb.analysis.aggregate import aggregate_run
    from jaxrl_hb.launch.results import eval_result, expected_return_line
    from jaxrl_hb.store import rundir

    config, out, lanes, host = (
        opened.plan.config,
        opened.plan.out,
        opened.plan.lanes,
        opened.host,
    )
    train_seconds = time.perf_counter() - opened.start
    final_step = int(host.fetch(opened.state.env_steps)[0])
    if config.video_every:
        path = warn_on_failure(opened, "the video", record_video, opened, final_step)
        if path is not None:
            opened.progress.say(f"video of lane 0 -> {path}")
    opened.progress.say(f"evaluating {config.eval_episodes} greedy episodes per lane...")
    evaluate = opened.runtime.policy.evaluate
    returns, lengths = host.fetch(evaluate(opened.state.agent, opened.eval_keys))
    result = {"env_steps": final_step, **eval_result(config, lanes, returns, lengths)}
    single = result["lanes"][0] if len(lanes) == 1 else {"returns": None, "lengths": None}
    result.update(
        returns=single["returns"], lengths=single["lengths"], train_seconds=round(train_seconds, 1)
    )
    if not host.leader:
        return 0
    try:
        rundir.write_json(os.path.join(out, rundir.EVAL_FILE), result)
    except OSError as err:
        raise write_failure(opened, rundir.EVAL_FILE, err) from None
    if len(lanes) > 1:
        # Sweeps and multi-seed runs: per-value means with bootstrap intervals.
        summary = warn_on_failure(opened, "the sweep summary", aggregate_run, out)
        for line in (summary or {"table": ""})["table"].splitlines():
            opened.progress.say(line)
    opened.progress.say(
        f"done in {train_seconds:.0f}s: greedy return {result['return_mean']:.1f} "
        f"+- {result['return_std']:.1f} over {config.eval_episodes} episodes"
        + (f" x {len(lanes)} lanes" if len(lanes) > 1 else "")
        + f" -> {out}"
    )
    expected = expected_return_line(config, final_step)
    if expected is not None:
        opened.progress.say(expected)
    return 0


def train_run(plan: Plan) -> int:
    """Open the run, train it, finish it; the writers and host envs close on every path."""
    from jaxrl_hb.store import checkpoint

    # For the rest of the process: a failed save's abandoned writes may report late.
    checkpoint.drop_abandoned_write_reports()
    opened = open_run(plan)
    try:
        code = run_chunks(opened)
        close_writers(opened)
        return code if code is not None else finish(opened)
    finally:
        closers = [opened.writer.close, opened.runtime.close]
        if not opened.failed:  # see write_failure: a failed manager is left to the exit
            closers.insert(0, opened.manager.close)
        for close in closers:
            try:
                close()
            except Exception:  # already reported (a failed write closes these first)
                pass
        if opened.lock is not None:
            opened.lock.release()


def main(argv=None) -> int:
    # orbax logs a failed save's every thread as an ERROR with its traceback (hundreds of
    # lines on a full disk); the same failure reaches us as an exception and is reported
    # in one line (`write_failure`), so only orbax's CRITICAL records are shown.
    logging.getLogger("absl").setLevel(logging.CRITICAL)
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
    except WriteFailure as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_WRITE_FAILED
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
