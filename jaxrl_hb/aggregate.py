"""`python -m jaxrl_hb.aggregate RUN_DIR`: per-value means and bootstrap intervals of a
sweep's lanes, with figures. The entry point only; the work is `jaxrl_hb.analysis.aggregate`
(which imports neither jax nor mujoco).
"""

import sys

from jaxrl_hb.analysis.aggregate import aggregate_run, main

__all__ = ["aggregate_run", "main"]

if __name__ == "__main__":
    sys.exit(main())
