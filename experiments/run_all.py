"""Every experiment of experiments/ at one budget, one after another.

    python experiments/run_all.py --budget cpu            # all six, cheapest first
    python experiments/run_all.py --budget cpu dqn_gamma  # only the ones named
    python experiments/run_all.py --budget long --seeds 2 dqn_baseline dqn_memory
                                                          # add seeds to finished ones

An experiment whose finished record is kept (figures/<budget>_run/eval.json) and whose
run directory is absent is skipped; --rerun trains it again.

Each experiment resumes where it stopped if its run directory already holds a checkpoint
of the same settings, so rerunning this command after an interruption continues the
chain instead of starting it over.
"""

import os
import sys

# experiments/ is not installed: its runner is found from the repository root.
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from experiments.runner.experiment import (  # noqa: E402
    BUDGETS,
    record_dir,
    refresh_readme_table,
    run_dir,
    run_experiment,
)
from jaxrl_hb.core.errors import OneLineParser  # noqa: E402
from jaxrl_hb.launch.config import ConfigError  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
# Hopper's sweeps take minutes at the cpu budget, Breakout's take hours: cheapest first,
# so an interrupted chain has finished the most experiments.
ORDER = ("ddpg_gamma", "ddpg_memory", "dqn_baseline", "dqn_gamma", "dqn_exploration", "dqn_memory")


def already_kept(out: str, kept: str) -> bool:
    """True when the experiment finished in an earlier run (its record, eval.json
    included, is committed under figures/) and this machine holds no run directory to
    resume: the checkpoints stay on the machine that trained, so a fresh machine would
    otherwise train the finished experiment again from step 0."""
    return not os.path.isdir(out) and os.path.isfile(os.path.join(kept, "eval.json"))


def main(argv=None) -> int:
    parser = OneLineParser(
        prog="python experiments/run_all.py",
        description="Run every experiment (or the named ones) at one budget, in turn.",
    )
    parser.add_argument("--budget", choices=BUDGETS, default="smoke")
    parser.add_argument(
        "names", nargs="*", help=f"experiments to run (default: {', '.join(ORDER)})"
    )
    parser.add_argument(
        "--refresh-tables",
        action="store_true",
        help="rewrite each README's budget table from its experiment.json and exit",
    )
    parser.add_argument(
        "--rerun",
        action="store_true",
        help="train an experiment again even when its finished record is already kept",
    )
    parser.add_argument(
        "--seeds",
        type=int,
        help="seeds per swept value: a finished experiment's kept record with fewer gets "
        "the missing ones trained and merged (as run.py --seeds)",
    )
    args = parser.parse_args(argv)
    if args.seeds is not None and args.seeds < 1:
        parser.error(f"--seeds {args.seeds} is invalid: must be at least 1")
    unknown = [name for name in args.names if name not in ORDER]
    if unknown:
        parser.error(f"unknown experiment {unknown[0]!r}: must be one of {', '.join(ORDER)}")
    if args.refresh_tables:
        for name in args.names or ORDER:
            if refresh_readme_table(os.path.join(HERE, name)):
                print(f"experiments/{name}/README.md: budget table rewritten")
        return 0
    for name in args.names or ORDER:
        folder, budget = os.path.join(HERE, name), args.budget
        figures = os.path.join(folder, "figures")
        kept = record_dir(figures, budget)
        try:
            # Without --seeds the budget trains (or resumes) in its plain run directory.
            plain = run_dir(folder, budget)
            if not args.rerun and args.seeds is None and already_kept(plain, kept):
                print(f"{name} ({budget}): finished, its record is kept in {kept}; skipped")
                continue
            code = run_experiment(folder, budget, None, figures, seeds=args.seeds)
        except ConfigError as err:
            print(f"error: {name}: {err}", file=sys.stderr)
            return 2
        if code != 0:
            return code
    return 0


if __name__ == "__main__":
    sys.exit(main())
