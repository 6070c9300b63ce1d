"""metrics.jsonl, read: the one reader of a run's records (plots, aggregate, resume, the
notebook), their grouping by lane, and the one list of plotted metrics.

A record is one lane's chunk: env_step, episodes, episode_return, episode_length,
updates and wall_time; each agent metric its update returned; `eval_return` when a
periodic evaluation ran (and `eval_return_actor`, the same games played by the trained
actor or Q-network, when `eval_return` is of its average); and in a sweep `lane` plus
the lane's seed and swept values.
"""

import gzip
import itertools
import json
import os
import shutil

# The TD loss of the value network, as each algorithm's update names it.
TD_LOSSES = ("critic_loss", "loss")
# Derived on reading (not stored): the TD loss over the squared mean value, the squared
# TD error relative to |Q|. The raw loss grows with the value scale r / (1 - gamma), so
# only this ratio compares runs of different discount factors.
NORMALISED_LOSS = "normalised_loss"
# Agent metrics drawn as curves (the losses figure), in panel order; a run plots those it has.
PLOTTED_METRICS = ("critic_loss", "actor_loss", "loss", NORMALISED_LOSS, "q_mean", "epsilon")


# A kept copy of a run's metrics is gzipped (a 100k-step Breakout run logs ~6 MB).
COMPRESSED = ".gz"


def stored_path(path: str) -> str:
    """`path` (a metrics.jsonl) if it exists, else its gzipped copy if that does, else
    `path`: where a run's records are, written live or kept compressed."""
    if not os.path.exists(path) and os.path.exists(path + COMPRESSED):
        return path + COMPRESSED
    return path


def compress_copy(source: str, dest: str) -> str:
    """Copy the metrics.jsonl `source` to `dest` + ".gz" (reproducible: no mtime); -> it."""
    target = dest + COMPRESSED
    with open(source, "rb") as raw, gzip.GzipFile(target, "wb", mtime=0) as packed:
        shutil.copyfileobj(raw, packed)
    return target


def read_metrics(path: str) -> list[dict]:
    """The records of a metrics.jsonl (or of its gzipped copy, see `stored_path`) in file
    order, up to the first line that does not parse, each with its derived
    `normalised_loss` where it has a TD loss and a mean Q.

    A run that is still training (or was killed) can leave a half-written last line; what
    came before it is complete.
    """
    path = stored_path(path)
    records = []
    opener = gzip.open if path.endswith(COMPRESSED) else open
    with opener(path, "rt") as f:
        for line in f:
            if not line.strip():
                continue
            try:
                records.append(with_normalised_loss(json.loads(line)))
            except json.JSONDecodeError:
                break
    return records


def td_loss(record: dict) -> float | None:
    """The record's TD loss under whichever name its algorithm logs it (TD_LOSSES), or
    None when it has none (e.g. a chunk before the first update)."""
    return next((record[k] for k in TD_LOSSES if record.get(k) is not None), None)


def with_normalised_loss(record: dict) -> dict:
    """The record, plus `normalised_loss` = TD loss / q_mean^2 when both are logged."""
    loss = td_loss(record)
    q_mean = record.get("q_mean")
    if loss is not None and q_mean:  # no ratio for a zero or missing mean Q
        record[NORMALISED_LOSS] = loss / q_mean**2
    return record


def records_until(records: list[dict], last_env_step: int) -> list[dict]:
    """The leading records up to (and including) env step `last_env_step`."""
    return list(itertools.takewhile(lambda r: r["env_step"] <= last_env_step, records))


def lanes_of(records: list[dict]) -> dict[int, list[dict]]:
    """Records per lane index, in file order; a single run (no "lane" key) is lane 0."""
    by_lane: dict[int, list[dict]] = {}
    for record in records:
        by_lane.setdefault(record.get("lane", 0), []).append(record)
    return by_lane


def lane_values_of(record: dict) -> dict:
    """A sweep lane's seed and swept values, as its record carries them: the fields from
    `lane` to `wall_time` (the launcher writes a sweep record's metrics, then `lane`, the
    seed and the swept fields in sweep order, then `wall_time`; fields derived on reading
    come after it). {} for a single run's record, which carries none."""
    keys = list(record)
    if "lane" not in keys:
        return {}
    after = keys[keys.index("lane") + 1 :]
    end = after.index("wall_time") if "wall_time" in after else len(after)
    return {k: record[k] for k in after[:end]}


def lane_label(record: dict) -> str:
    """What sets a lane apart, from one of its records: its config values (seed and swept
    fields), e.g. "seed=1, gamma=0.9"; "run" for a single run, whose records carry none."""
    values = lane_values_of(record)
    return ", ".join(f"{k}={v}" for k, v in values.items()) or "run"
