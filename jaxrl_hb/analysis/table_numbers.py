"""Returns as the tables print them: one rule for a whole table, so that its columns
line up and a Hopper table whose early returns sit below 100 does not mix "96.0" with
"3143"."""

import math


def decimals_for(values) -> int:
    """Whole numbers when any value reaches 100 (MuJoCo returns), one decimal otherwise
    (Atari game scores, where 3.3 and 5.9 differ). NaN and None are ignored."""
    present = [v for v in values if v is not None and not math.isnan(v)]
    return 0 if any(abs(v) >= 100 for v in present) else 1


def format_return(value, decimals: int) -> str:
    """`value` with `decimals` decimals; "-" for a missing one (None or NaN)."""
    if value is None or math.isnan(value):
        return "-"
    return f"{value:.{decimals}f}"
