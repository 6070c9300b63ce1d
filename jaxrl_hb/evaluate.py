"""`python -m jaxrl_hb.evaluate RUN_DIR [--step N] [--episodes K]`: greedy episodes and a
video from a run's checkpoint. The entry point only; the work is `jaxrl_hb.launch.evaluate`.
"""

import sys

from jaxrl_hb.launch.evaluate import main

__all__ = ["cli", "main"]


def cli() -> None:
    """The console script (`jaxrl-hb-eval`)."""
    sys.exit(main())


if __name__ == "__main__":
    cli()
