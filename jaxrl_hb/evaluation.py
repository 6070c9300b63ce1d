"""The greedy-evaluation record that `run.py` (eval.json at the end of training) and
`evaluate.py` (evaluations/step_<N>/eval.json) both write."""

import numpy as np

from jaxrl_hb.config import RunConfig, lane_values


def eval_result(config: RunConfig, lanes, returns, lengths) -> dict:
    """Means over every lane and episode, and each lane's own record.

    returns, lengths: [lanes, episodes] (host arrays); lanes: the scalar lane configs.
    """
    returns, lengths = np.asarray(returns), np.asarray(lengths)
    return {
        "episodes": int(config.eval_episodes),
        "return_mean": float(returns.mean()),
        "return_std": float(returns.std()),
        "lanes": [
            {
                **lane_values(lane, config),
                "return_mean": float(r.mean()),
                "return_std": float(r.std()),
                "returns": [float(x) for x in r],
                "lengths": [int(n) for n in n_steps],
            }
            for lane, r, n_steps in zip(lanes, returns, lengths, strict=True)
        ],
    }
