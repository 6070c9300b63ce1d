"""PNG curves of a run's metrics (matplotlib, headless)."""

import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from jaxrl_hb.store.metrics import PLOTTED_METRICS, lane_label, lanes_of  # noqa: E402


def series(records: list[dict], key: str):
    points = [(r["env_step"], r[key]) for r in records if r.get(key) is not None]
    return [p[0] for p in points], [p[1] for p in points]


def _by_lane(records: list[dict]) -> dict:
    """Records grouped by sweep lane, labelled by what sets the lane apart."""
    return {lane_label(rows[0]): rows for rows in lanes_of(records).values()}


def plot_run(records: list[dict], plots_dir: str, title: str) -> list[str]:
    """Write returns.png and losses.png from metrics.jsonl records; return their paths."""
    os.makedirs(plots_dir, exist_ok=True)
    paths = []

    lanes = _by_lane(records)
    fig, ax = plt.subplots(figsize=(6, 4), dpi=100)
    for name, rows in lanes.items():
        prefix = "" if len(lanes) == 1 else f"{name}: "
        line = ax.plot(*series(rows, "episode_return"), label=f"{prefix}training return")[0]
        # eval_return_actor: eval_return is of an averaged policy (DDPG's actor, DQN's
        # Q-network), this of the trained one itself
        averaged = any(r.get("eval_return_actor") is not None for r in rows)
        if any(r.get("eval_return") is not None for r in rows):
            ax.plot(
                *series(rows, "eval_return"),
                "o--",
                color=line.get_color(),
                label=f"{prefix}greedy return{' of the average' if averaged else ''} (eval)",
            )
        if averaged:
            ax.plot(
                *series(rows, "eval_return_actor"),
                "x:",
                color=line.get_color(),
                label=f"{prefix}greedy return of the trained policy (eval)",
            )
    ax.set_xlabel("env steps")
    ax.set_ylabel("return")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize="small")
    paths.append(os.path.join(plots_dir, "returns.png"))
    fig.tight_layout()
    fig.savefig(paths[-1])
    plt.close(fig)

    loss_keys = [k for k in PLOTTED_METRICS if any(r.get(k) is not None for r in records)]
    fig, axes = plt.subplots(
        1, max(len(loss_keys), 1), figsize=(4 * max(len(loss_keys), 1), 3.5), dpi=100, squeeze=False
    )
    for ax, key in zip(axes[0], loss_keys):
        for rows in lanes.values():
            ax.plot(*series(rows, key))
        ax.set_xlabel("env steps")
        ax.set_ylabel(key.replace("_", " "))
        ax.grid(alpha=0.3)
    fig.suptitle(title)
    paths.append(os.path.join(plots_dir, "losses.png"))
    fig.tight_layout()
    fig.savefig(paths[-1])
    plt.close(fig)
    return paths
