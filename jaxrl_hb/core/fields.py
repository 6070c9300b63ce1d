"""What every algorithm's config module builds on: the one-line input error and the
field declaration, one per setting.

A setting is declared once, with `setting(default, help, sweep=..., check=...)`: that
declaration gives its CLI flag (`flag`), its `--help` text (`help_text`), its default,
its per-field check (run by `check_fields`) and, if `sweep=True`, its leaf in the
algorithm's hyperparameters (`hparams_class`, `to_hparams`). Checks that relate two
fields stay explicit code in the config modules.

Kept free of any algorithm so that `launch/config.py` and each `algos/<name>/config.py`
can import it without importing each other.
"""

import dataclasses
import functools
import math
from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
from flax import struct

from jaxrl_hb.core.errors import ConfigError


class Check(NamedTuple):
    """A per-field check: `test(value)` is True for an allowed value; `allowed` says what
    is allowed, the end of the error message ("... is invalid: must be <allowed>")."""

    test: Callable[[object], bool]
    allowed: str


def in_range(low, high, *, low_open=False, high_open=False) -> Check:
    """low <= value <= high, either end open: in_range(0, 1, low_open=True) is (0, 1]."""

    def test(value):
        above = low < value if low_open else low <= value
        below = value < high if high_open else value <= high
        return above and below

    brackets = ("(" if low_open else "[", ")" if high_open else "]")
    return Check(test, f"in {brackets[0]}{low}, {high}{brackets[1]}")


def greater_than(low) -> Check:
    return Check(lambda value: value > low, f"> {low}")


def at_least(low, allowed: str | None = None) -> Check:
    """value >= low; `allowed` words it for the user when the bare bound would not."""
    return Check(lambda value: value >= low, allowed or f">= {low}")


def positive_integer(allowed: str = "a positive integer") -> Check:
    return at_least(1, allowed)


def one_of(choices) -> Check:
    choices = list(choices)
    return Check(lambda value: value in choices, f"one of {choices}")


def widths() -> Check:
    """Hidden layer widths: a non-empty tuple of positive integers."""
    return Check(
        lambda value: len(value) > 0 and all(w >= 1 for w in value),
        "one or more positive widths, e.g. 256,256",
    )


def setting(default, help: str, *, sweep: bool = False, check: Check | None = None):
    """A config field declared once.

    help: what it does (`--help` adds what `check` allows);
    sweep: a hyperparameter leaf of the algorithm (`to_hparams`), so a comma list of
      values on the CLI sweeps it as lanes of one vmapped program;
    check: what a single value must be (`check_fields`), or None.
    """
    metadata = {"help": help, "sweep": sweep, "check": check}
    return dataclasses.field(default=default, metadata=metadata)


def flag(name: str) -> str:
    """The CLI spelling of a field: actor_lr -> actor-lr."""
    return name.replace("_", "-")


def help_text(field: dataclasses.Field) -> str:
    """A field's `--help` line: its help, then what its check allows."""
    check = field.metadata.get("check")
    return f"{field.metadata['help']}, {check.allowed}" if check else field.metadata["help"]


def reject(config, name: str, allowed: str):
    """Raise the one-line error for field `name` of `config`: its value and what is allowed."""
    raise ConfigError(f"{flag(name)}={getattr(config, name)!r} is invalid: must be {allowed}")


# Every integer setting becomes an int32 leaf or shape inside the jitted program.
INT_LIMIT = 2**31 - 1


def representable(value) -> str | None:
    """What a float or integer setting must be to reach the program intact, where `value`
    is not: a finite float (inf and nan pass every `>` check and then break the run), an
    integer of int32's range. None where it is fine."""
    if isinstance(value, float) and not math.isfinite(value):
        return "a finite number"
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) > INT_LIMIT:
        return f"an integer of at most {INT_LIMIT:,} in size"
    return None


def check_fields(config) -> None:
    """Run every field's own check, in declaration order, after the check that its value
    is representable at all; reject the first that fails."""
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        allowed = representable(value)
        if allowed is not None:
            reject(config, f.name, allowed)
        check = f.metadata.get("check")
        if check is not None and not check.test(value):
            reject(config, f.name, check.allowed)


def sweepable(config_cls) -> tuple[str, ...]:
    """The names of a config class's fields declared with sweep=True, in declaration order."""
    return tuple(f.name for f in dataclasses.fields(config_cls) if f.metadata.get("sweep"))


@functools.cache
def hparams_class(config_cls) -> type:
    """The struct dataclass of `config_cls`'s sweepable fields, each an array leaf.

    Named after the config class (DDPGRunConfig -> DDPGHParams); built once per class.
    """
    name = config_cls.__name__.removesuffix("RunConfig") + "HParams"
    doc = (
        "Sweepable hyperparameters: scalar array leaves (int32 or float32) per lane, "
        f"the fields of {config_cls.__name__} declared with sweep=True."
    )
    annotations = {field: jax.Array for field in sweepable(config_cls)}
    namespace = {"__annotations__": annotations, "__doc__": doc, "__module__": __name__}
    return struct.dataclass(type(name, (), namespace))


def to_hparams(config):
    """The sweepable fields of `config` as scalar array leaves: int32 for integer
    settings, float32 for the rest."""
    values = {}
    for name in sweepable(type(config)):
        value = getattr(config, name)
        is_int = isinstance(value, int) and not isinstance(value, bool)
        values[name] = jnp.asarray(value, jnp.int32 if is_int else jnp.float32)
    return hparams_class(type(config))(**values)
