"""What every algorithm's config module builds on: the one-line input error, documented
fields, and the sweepable hyperparameters as array leaves.

Kept free of any algorithm so that `config.py` and each `algos/<name>/config.py` can
import it without importing each other.
"""

import dataclasses

import jax.numpy as jnp

from jaxrl_hb.core.errors import ConfigError


def setting(default, help: str, **metadata):
    """A config field whose `--help` text travels with it (`metadata["help"]`)."""
    return dataclasses.field(default=default, metadata={"help": help, **metadata})


def flag(name: str) -> str:
    """The CLI spelling of a field: actor_lr -> actor-lr."""
    return name.replace("_", "-")


def reject(config, name: str, allowed: str):
    """Raise the one-line error for field `name` of `config`: its value and what is allowed."""
    raise ConfigError(f"{flag(name)}={getattr(config, name)!r} is invalid: must be {allowed}")


def hparams_from(hparams_cls, config):
    """The fields of `hparams_cls` (a struct dataclass) read from `config` as scalar array
    leaves: int32 for integer settings, float32 for the rest."""
    values = {}
    for f in dataclasses.fields(hparams_cls):
        value = getattr(config, f.name)
        is_int = isinstance(value, int) and not isinstance(value, bool)
        values[f.name] = jnp.asarray(value, jnp.int32 if is_int else jnp.float32)
    return hparams_cls(**values)


def hparam_names(hparams_cls) -> tuple[str, ...]:
    """The sweepable field names: every field of an algorithm's HParams."""
    return tuple(f.name for f in dataclasses.fields(hparams_cls))
