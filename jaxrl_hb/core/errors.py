"""The one error type for bad user input: importable without jax (analysis uses it)."""


class ConfigError(ValueError):
    """Bad user input; its message is one line naming the field, value and what is allowed."""
