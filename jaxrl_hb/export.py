"""`python -m jaxrl_hb.export RUN_DIR OUT [--step N] [--lane L]`: a trained agent as a
parameters-only policy file. The entry point only; the work is `jaxrl_hb.launch.export`.
"""

import sys

from jaxrl_hb.launch.export import main

__all__ = ["cli", "main"]


def cli() -> None:
    """The console script (`jaxrl-hb-export`)."""
    sys.exit(main())


if __name__ == "__main__":
    cli()
