"""Bad user input, reported in one line: the error type and the argument parser every
command uses. Importable without jax (analysis and the benchmark scripts use it)."""

import argparse
import sys

# The exit status of every command for bad input (argparse's own).
EXIT_BAD_INPUT = 2


class ConfigError(ValueError):
    """Bad user input; its message is one line naming the field, value and what is allowed."""


class OneLineParser(argparse.ArgumentParser):
    """argparse whose errors are one line, `error: ...` on stderr and exit 2, instead of
    the usage block and a program-name prefix.

    Flags must be spelled out: argparse's prefix matching would read a flag meant for
    the command a wrapper passes its unknown flags on to (`--seed` for a wrapper's own
    `--seeds`) as its own, silently.
    """

    def __init__(self, *args, allow_abbrev: bool = False, **kwargs):
        super().__init__(*args, allow_abbrev=allow_abbrev, **kwargs)

    def error(self, message):
        print(f"error: {message}", file=sys.stderr)
        sys.exit(EXIT_BAD_INPUT)
