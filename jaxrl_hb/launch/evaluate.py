"""CLI: `python -m jaxrl_hb.evaluate RUN_DIR [--step N] [--episodes K] [--no-video]
[--trained-actor]`, and `python -m jaxrl_hb.evaluate RUN_DIR|POLICY --native [--lane L]`.

Greedy episodes of every lane from a run's latest (or chosen) checkpoint, and a video of
one episode. Only the agent is read from the checkpoint (never the replay), and nothing
the training wrote is touched: results go to RUN_DIR/evaluations/step_<N>/ as eval.json
and lane<L>.mp4. With the run's own episode count, the returns at the final checkpoint
are the ones in the run's eval.json (same keys, same games). `--trained-actor` plays a
run with an averaged actor or Q-network (`--actor-average-tau`, `--policy-average-tau`)
through the trained one instead of its average, on the same games, into
RUN_DIR/evaluations/step_<N>_trained_actor/.

With `--native` the policy of one lane (or an exported policy) plays gymnasium's own env
instead (`launch/native.py`): results go to RUN_DIR/evaluations/native_step_<N>_lane<L>/ (or
POLICY/native/) as eval.json and episode0.mp4.
"""

import dataclasses
import os
import sys

from jaxrl_hb.core.errors import EXIT_BAD_INPUT, OneLineParser
from jaxrl_hb.launch.config import ConfigError, RunConfig, load_run_config, validate, validate_sweep

EVALUATIONS_DIR = "evaluations"


def parse_args(argv):
    parser = OneLineParser(
        prog="python -m jaxrl_hb.evaluate",
        description="Evaluate a run's checkpoint greedily and record a video.",
    )
    parser.add_argument(
        "run_dir",
        help="a run directory written by `python -m jaxrl_hb.run` (or, with --native, an "
        "exported policy)",
    )
    parser.add_argument("--step", type=int, help="checkpoint env step (default: the latest)")
    parser.add_argument("--episodes", type=int, help="episodes per lane (default: the run's)")
    parser.add_argument("--video-lane", type=int, default=0, help="lane to film (default 0)")
    parser.add_argument("--no-video", action="store_true", help="skip the video")
    parser.add_argument(
        "--trained-actor",
        action="store_true",
        help="for a run with an averaged policy (--actor-average-tau or "
        "--policy-average-tau): play the trained actor or Q-network, not its average",
    )
    parser.add_argument(
        "--native",
        action="store_true",
        help="play in gymnasium's own env (Hopper-v5 on MuJoCo, ALE/Breakout-v5)",
    )
    parser.add_argument("--lane", type=int, help="--native: the lane to play (default 0)")
    parser.add_argument(
        "--seed", type=int, help="--native: first episode's seed (default 0; episode i: seed + i)"
    )
    args = parser.parse_args(argv)
    for name in ("lane", "seed"):
        value = getattr(args, name)
        if value is not None and not args.native:
            raise ConfigError(
                f"--{name} is for --native play: the run's own evaluation plays every lane "
                "from its own seeds"
            )
        if value is not None and not 0 <= value < 2**31:
            raise ConfigError(f"{name}={value} is invalid: must be in [0, {2**31 - 1}]")
    args.lane = args.lane or 0
    args.seed = args.seed or 0
    return args


@dataclasses.dataclass(frozen=True)
class EvalPlan:
    config: RunConfig  # the run's config, with --episodes applied
    lanes: tuple
    run_dir: str
    step: int
    video_lane: int | None  # None: no video
    out_dir: str
    trained_actor: bool = False  # play the trained actor instead of its average


def prepare(argv) -> EvalPlan:
    """Check every input (run dir, config, checkpoint step, lane) before building anything."""
    from jaxrl_hb.store import checkpoint, rundir
    from jaxrl_hb.store import lock as runlock

    args = parse_args(argv)
    config = load_run_config(args.run_dir, flag="run_dir")
    if args.episodes is not None:
        if args.episodes < 1:
            raise ConfigError(f"episodes={args.episodes} must be >= 1")
        config = dataclasses.replace(config, eval_episodes=args.episodes)
    lanes = tuple(validate_sweep(validate(config)))
    if args.trained_actor:
        # An averaged actor or an averaged Q-network: a run's config has one of the two.
        flag = "actor_average_tau" if hasattr(config, "actor_average_tau") else "policy_average_tau"
        if not getattr(config, flag):
            raise ConfigError(
                f"--trained-actor: run_dir={args.run_dir!r} has no averaged policy "
                f"(--{flag.replace('_', '-')}): its greedy policy is the trained one already"
            )
    checkpoints = os.path.join(args.run_dir, rundir.CHECKPOINT_DIR)
    steps = checkpoint.finished_steps(checkpoints)
    if not steps:
        raise ConfigError(f"run_dir={args.run_dir!r} has no finished checkpoint to evaluate")
    step = steps[-1] if args.step is None else args.step
    if step not in steps:
        owner = runlock.holder(args.run_dir)
        if owner is not None and any(n.startswith(f"{step}.") for n in os.listdir(checkpoints)):
            raise ConfigError(
                f"step={step}: that checkpoint is still being written by the live run (pid "
                f"{owner['pid']} on {owner['host']}); evaluate it once it is finished"
            )
        raise ConfigError(f"step={step} has no checkpoint in {checkpoints} (there are {steps})")
    if not 0 <= args.video_lane < len(lanes):
        raise ConfigError(
            f"video-lane={args.video_lane} is not a lane of this run (0..{len(lanes) - 1})"
        )
    return EvalPlan(
        config=config,
        lanes=lanes,
        run_dir=args.run_dir,
        step=step,
        video_lane=None if args.no_video else args.video_lane,
        out_dir=os.path.join(
            args.run_dir,
            EVALUATIONS_DIR,
            f"step_{step}_trained_actor" if args.trained_actor else f"step_{step}",
        ),
        trained_actor=args.trained_actor,
    )


def load_agent(policy, lanes, hparams, run_dir: str, step: int):
    """The agent state [lanes] of checkpoint `step`, or a one-line ConfigError."""
    import jax

    from jaxrl_hb.launch.config import lane_keys
    from jaxrl_hb.store import checkpoint, rundir

    train_keys, _ = lane_keys(list(lanes))
    template = jax.jit(jax.vmap(policy.agent.init))(train_keys, hparams)
    try:
        agent_state, _ = checkpoint.restore_agent(
            os.path.join(run_dir, rundir.CHECKPOINT_DIR), step, template
        )
    except Exception as err:  # orbax raises many types for corrupt or mismatched files
        raise ConfigError(
            f"run_dir={run_dir!r}: checkpoint {step} cannot be read as this config's agent "
            f"({checkpoint.describe_error(err)})"
        ) from None
    return agent_state


def evaluate_run(plan: EvalPlan, say=print) -> dict:
    """Run the plan: eval.json (and a video) under plan.out_dir; returns the eval result."""
    import numpy as np

    from jaxrl_hb.algos import ALGOS
    from jaxrl_hb.launch.config import allocation, lane_keys, stack_lanes
    from jaxrl_hb.launch.results import eval_result
    from jaxrl_hb.store import rundir
    from jaxrl_hb.store.video import write_mp4

    config, lanes = plan.config, list(plan.lanes)
    shared = allocation(config)
    policy = ALGOS[config.algo].build_policy(shared, lanes)
    agent_state = load_agent(policy, lanes, stack_lanes(lanes), plan.run_dir, plan.step)
    if plan.trained_actor:  # the same program and games, acting as the trained actor
        agent_state = policy.agent.without_average(agent_state)
    _, eval_keys = lane_keys(lanes)
    say(
        f"evaluating checkpoint {plan.step:,}: {config.eval_episodes} greedy episodes x "
        f"{len(lanes)} lanes..."
    )
    returns, lengths = (np.asarray(x) for x in policy.evaluate(agent_state, eval_keys))
    result = {"checkpoint_step": plan.step, **eval_result(config, lanes, returns, lengths)}
    if plan.trained_actor:
        result["actor"] = "trained"
    os.makedirs(plan.out_dir, exist_ok=True)
    if plan.video_lane is not None:
        lane = plan.video_lane
        video = policy.record(agent_state, lane, eval_keys[lane])
        path = write_mp4(video.frames, os.path.join(plan.out_dir, f"lane{lane}.mp4"), video.fps)
        result["video"] = {
            # relative to eval.json's folder: the record stays true where the folder is moved
            "path": os.path.basename(path),
            "lane": lane,
            "return": video.score,
            "length": video.length,
            "frames": int(len(video.frames)),
        }
        say(f"video of lane {lane}: return {video.score:.1f}, {video.length} steps -> {path}")
    rundir.write_json(os.path.join(plan.out_dir, rundir.EVAL_FILE), result)
    say(
        f"greedy return {result['return_mean']:.1f} +- {result['return_std']:.1f} -> "
        f"{os.path.join(plan.out_dir, rundir.EVAL_FILE)}"
    )
    return result


def evaluate_native_cli(args, say=print) -> dict:
    """--native: the lane's (or exported) policy in gymnasium's env; returns the record."""
    import numpy as np

    from jaxrl_hb.launch.native import check_native, evaluate_native
    from jaxrl_hb.launch.policy import load_policy
    from jaxrl_hb.store import policy_file, rundir
    from jaxrl_hb.store.video import write_mp4

    if args.episodes is not None and args.episodes < 1:
        raise ConfigError(f"episodes={args.episodes} must be >= 1")
    exported = policy_file.is_policy(args.run_dir)
    policy = (
        load_policy(args.run_dir)
        if exported
        else load_policy(args.run_dir, lane=args.lane, step=args.step)
    )
    check_native(policy.spec.env)
    episodes = args.episodes or policy.config.eval_episodes
    say(f"playing {episodes} episodes of {policy!r} natively...")
    played = evaluate_native(policy, episodes, args.seed, film_first=not args.no_video)
    returns = np.array([e.score for e in played])
    out_dir = (
        os.path.join(args.run_dir, "native")
        if exported
        # one folder per lane: the lanes of a sweep played natively do not overwrite each other
        else os.path.join(
            args.run_dir, EVALUATIONS_DIR, f"native_step_{policy.spec.env_steps}_lane{args.lane}"
        )
    )
    result = {
        "env": policy.spec.env,
        "native": True,
        "env_steps": policy.spec.env_steps,
        **({} if exported else {"lane": args.lane}),
        "seed": args.seed,
        "episodes": episodes,
        "returns": [float(x) for x in returns],
        "lengths": [e.length for e in played],
        "return_mean": float(returns.mean()),
        "return_std": float(returns.std()),
    }
    os.makedirs(out_dir, exist_ok=True)
    if played[0].frames is not None:
        path = os.path.join(out_dir, "episode0.mp4")
        # relative to eval.json's folder, as the run evaluation's video
        result["video"] = os.path.basename(write_mp4(played[0].frames, path, played[0].fps))
    rundir.write_json(os.path.join(out_dir, rundir.EVAL_FILE), result)
    for index, episode in enumerate(played):
        say(f"episode {index}: return {episode.score:.1f}, {episode.length} steps")
    say(f"native return {result['return_mean']:.1f} +- {result['return_std']:.1f} -> {out_dir}")
    return result


def main(argv=None) -> int:
    try:
        args = parse_args(argv)
        if args.native:
            evaluate_native_cli(args)
            return 0
        evaluate_run(prepare(argv))
    except ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    return 0
