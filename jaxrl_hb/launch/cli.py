"""argparse generated from the run configs: every field of any algorithm's becomes a
documented flag, an algorithm's own marked with its name.

Flags default to None so the preset knows which values the user set explicitly.
Parse errors print one line (`error: ...`) and exit 2.
"""

import argparse

from jaxrl_hb.core.errors import OneLineParser
from jaxrl_hb.core.fields import help_text as field_help
from jaxrl_hb.launch.config import (
    ALGO_NAMES,
    ALL_FIELDS,
    DEFAULT_ALGO,
    OWNER,
    SWEEPABLE,
    ConfigError,
    RunConfig,
    flag,
    foreign_fields,
    from_preset,
)


def _widths(text: str) -> tuple:
    try:
        return tuple(int(w) for w in text.split(",") if w.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not comma-separated integers") from None


def _value_list(cast):
    def parse(text: str) -> tuple:
        try:
            return tuple(cast(v) for v in text.split(",") if v.strip())
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{text!r} is not a comma-separated list of {cast.__name__} values"
            ) from None

    return parse


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(
        prog="python -m jaxrl_hb.run",
        description="Train an algorithm of the registry on its env as one jitted program "
        f"({', '.join(ALGO_NAMES)}). Values not given come from the --preset (listed below) of "
        "the --algo; shown defaults are the 'default' preset's. A flag marked [algo only] "
        "is refused with any other --algo.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    defaults = {algo: from_preset("default", algo=algo) for algo in ALGO_NAMES}
    for f in ALL_FIELDS:
        if f.name == "sweep":  # built from comma lists given to sweepable flags
            continue
        option = "--" + flag(f.name)
        owner = OWNER.get(f.name)
        values = {
            algo: getattr(config, f.name)
            for algo, config in defaults.items()
            if owner in (None, algo)
        }
        default = next(iter(values.values()))
        if owner is not None:
            help_text = f"[{owner} only] {field_help(f)} (default: {default})"
        elif len(set(map(repr, values.values()))) == 1:
            help_text = f"{field_help(f)} (default: {default})"
        else:
            shown = ", ".join(f"{algo} {value}" for algo, value in values.items())
            help_text = f"{field_help(f)} (default: {shown})"
        if f.name in SWEEPABLE:
            help_text += "; a comma list sweeps it as lanes of one vmap"
            parser.add_argument(
                option,
                type=_value_list(type(default)),
                default=None,
                metavar="V[,V...]",
                help=help_text,
            )
        elif f.type is bool or isinstance(default, bool):
            parser.add_argument(
                option, action=argparse.BooleanOptionalAction, default=None, help=help_text
            )
        elif isinstance(default, tuple):
            parser.add_argument(option, type=_widths, default=None, metavar="W,W", help=help_text)
        else:
            parser.add_argument(option, type=type(default), default=None, help=help_text)
    parser.add_argument(
        "--resume",
        metavar="DIR",
        default=None,
        help="continue the run in DIR from its latest checkpoint, with DIR/config.json; "
        "only --total-steps may be given with it (to extend the run)",
    )
    parser.add_argument(
        "--wandb",
        metavar="PROJECT",
        default=None,
        help="also stream each metrics record to the Weights & Biases project PROJECT, one "
        'W&B run per lane (pip install ".[wandb]"; WANDB_MODE=offline logs locally); may be '
        "given with --resume",
    )
    # ArgumentDefaultsHelpFormatter would print "(default: None)"; ours says the real one.
    parser.formatter_class = argparse.HelpFormatter
    return parser


def parse_args(argv=None) -> tuple[RunConfig | None, str | None, dict]:
    """Parse argv into (config, resume_dir, overrides).

    A new run gets its config from the preset with the explicit flags on top; a resumed
    run (config None) gets it later from its directory, and `overrides` holds the flags.
    """
    config, resume, overrides, _ = parse_run(argv)
    return config, resume, overrides


def parse_run(argv=None) -> tuple[RunConfig | None, str | None, dict, str | None]:
    """`parse_args`'s (config, resume_dir, overrides) and the --wandb project (or None):
    where the metrics also go, not part of the config (config.json never holds it)."""
    args = vars(build_parser().parse_args(argv))
    wandb = args.pop("wandb")
    config, resume, overrides = _parse(args)
    return config, resume, overrides, wandb


def _parse(args: dict) -> tuple[RunConfig | None, str | None, dict]:
    resume = args.pop("resume")
    preset = args.pop("preset")
    overrides = {k: v for k, v in args.items() if v is not None}
    for name, value in overrides.items():
        if name in SWEEPABLE and len(value) == 0:
            raise ConfigError(f"{flag(name)} was given no value")
        if isinstance(value, str) and not value.strip():  # e.g. --env "" from an unset variable
            raise ConfigError(f"{flag(name)}={value!r} is invalid: it is empty")
    if preset is not None and not preset.strip():
        raise ConfigError(f"preset={preset!r} is invalid: name a preset (e.g. default, paper)")
    if resume is not None:
        extra = sorted(set(overrides) - {"total_steps"}) + (["preset"] if preset else [])
        if extra:
            flags = ", ".join("--" + k.replace("_", "-") for k in extra)
            raise ConfigError(
                f"resume={resume!r} takes its config from the run directory: "
                f"only --total-steps may be given with it, not {flags}"
            )
        overrides = {k: v[0] if k in SWEEPABLE else v for k, v in overrides.items()}
        return None, resume, overrides
    algo = overrides.get("algo", DEFAULT_ALGO)
    foreign = foreign_fields(algo, overrides)
    if foreign:
        name = foreign[0]
        raise ConfigError(
            f"--{flag(name)} is a {OWNER[name]} setting: --algo {algo} does not use it"
        )
    sweep = tuple((k, v) for k, v in overrides.items() if k in SWEEPABLE and len(v) > 1)
    scalars = {k: (v[0] if k in SWEEPABLE else v) for k, v in overrides.items()}
    return from_preset(preset or "default", **scalars, sweep=sweep), None, scalars


def parse_config(argv=None) -> RunConfig:
    """Parse argv of a new run into a RunConfig (preset first, explicit flags on top)."""
    config, _, _ = parse_args(argv)
    return config


__all__ = ["ConfigError", "build_parser", "parse_args", "parse_config", "parse_run"]
