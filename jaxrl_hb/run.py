"""`python -m jaxrl_hb.run --algo ddpg --env hopper [...]`: train an algorithm on an env.

The entry point only; the run itself is `jaxrl_hb.launch.train` (`--help` lists every flag).
"""

import os
import sys

from jaxrl_hb.launch.train import EXIT_WRITE_FAILED, main

__all__ = ["cli", "main"]


def cli() -> None:
    """`python -m jaxrl_hb.run` and the console script `jaxrl-hb-train`."""
    exit_code = main()
    if exit_code == EXIT_WRITE_FAILED:
        # orbax leaves the asyncio tasks of a failed save behind; collected at interpreter
        # exit, each prints a traceback under the one-line error. Everything worth keeping
        # is closed and on disk by now, so leave without that clean-up.
        sys.stderr.flush()
        sys.stdout.flush()
        os._exit(exit_code)
    sys.exit(exit_code)


if __name__ == "__main__":
    cli()
