"""Move a host-env run's checkpoints from the two-loop layout to the one loop's.

    python scripts/migrate_host_checkpoints.py RUN_DIR

Before the loops were merged, a Breakout run's state kept the games it acts on at the
top (`obs`, `first`); `loop.LoopState` keeps them under `env` (a `HostCarry`). Every
other leaf is unchanged. Each checkpoint step is rewritten in place (into a new folder,
then swapped in), so `--resume` continues such a run. Steps already in the new layout
are left alone; the old folders are kept as `<step>.old` until all steps are done.
"""

import os
import shutil
import sys

import orbax.checkpoint as ocp


def migrate_tree(tree: dict) -> dict | None:
    """The stored tree in the new layout, or None when it already is."""
    if "env" in tree or not {"obs", "first"} <= set(tree):
        return None
    moved = {k: v for k, v in tree.items() if k not in ("obs", "first")}
    moved["env"] = {"obs": tree["obs"], "first": tree["first"]}
    return moved


def migrate(run_dir: str) -> list[int]:
    directory = os.path.abspath(os.path.join(run_dir, "checkpoints"))
    steps = sorted(int(n) for n in os.listdir(directory) if n.isdigit())
    done = []
    for step in steps:
        path = os.path.join(directory, str(step))
        tree = ocp.StandardCheckpointer().restore(os.path.join(path, "default"))
        moved = migrate_tree(tree)
        if moved is None:
            continue
        staging = os.path.join(directory, "migrating")
        shutil.rmtree(staging, ignore_errors=True)
        manager = ocp.CheckpointManager(staging, options=ocp.CheckpointManagerOptions(create=True))
        manager.save(step, args=ocp.args.StandardSave(moved))
        manager.wait_until_finished()
        os.rename(path, path + ".old")
        os.rename(os.path.join(staging, str(step)), path)
        shutil.rmtree(staging)
        done.append(step)
    for step in done:
        shutil.rmtree(os.path.join(directory, f"{step}.old"))
    return done


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__.strip().splitlines()[2].strip())
    print(
        f"migrated checkpoint steps: {migrate(sys.argv[1]) or 'none (already in the new layout)'}"
    )
