"""`rc-testbed collect`: record a dataset with worker processes, resumably.

Each episode is written atomically by its worker, so a killed collection keeps
every finished episode; running the same command again skips them and records
only the rest. Workers are separate processes started with `spawn` (a forked
GL context is not safe), each with its own EGL context.
"""

from __future__ import annotations

import logging
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from rc_testbed.collect.episode import CollectConfig, record_episode
from rc_testbed.collect.plan import get_plan, schedule
from rc_testbed.data import finished_episodes, init_dataset, write_episode
from rc_testbed.data.lock import DatasetLock
from rc_testbed.workers import pool as worker_pool

logger = logging.getLogger(__name__)


def _record_and_write(job) -> tuple[int, int, str]:
    out_dir, config, item, index = job
    # One process per core already: keep each from oversubscribing the CPU.
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    cars, state, attrs = record_episode(item, index, config)
    write_episode(out_dir, index, cars, state, attrs)
    return index, sum(len(c["gate"]) for c in cars), attrs["end_status"]


def collect(out_dir, config: CollectConfig, workers: int = 1, progress: bool = True) -> dict:
    """Record `config.episodes` episodes into `out_dir` (resuming); returns run statistics."""
    out_dir = Path(out_dir)
    plan = get_plan(config.plan)
    with DatasetLock(out_dir):
        init_dataset(out_dir, {"config": config.to_dict(), "seed": config.seed, "plan": [i.to_dict() for i in plan]})
        order = schedule(plan, config.episodes)  # prefix-stable: growing a dataset keeps episodes 0..n-1
        done = finished_episodes(out_dir)
        jobs = [(str(out_dir), config, plan[order[i]], i) for i in range(config.episodes) if i not in done]
        stats = run_jobs(out_dir, jobs, workers, _record_and_write, "collect", progress)
    stats["episodes_skipped"] = len(done & set(range(config.episodes)))
    stats["sim_s"] = stats["episodes_recorded"] * config.episode_seconds
    return stats


def run_jobs(out_dir, jobs, workers: int, work, desc: str, progress: bool) -> dict:
    """Run episode jobs (`work(job) -> (index, frames, end status)`) with a progress bar; returns statistics.

    Ctrl-C stops the workers; every episode written before it stays on disk.
    """
    stats: dict[str, Any] = {"episodes_recorded": 0, "frames_recorded": 0, "wall_s": 0.0, "end_status": {}}
    if not jobs:
        return stats
    bar = _progress_bar(len(jobs), progress, desc)
    start = time.perf_counter()
    try:
        for _, frames, status in _run(jobs, workers, work):
            stats["episodes_recorded"] += 1
            stats["frames_recorded"] += frames
            stats["end_status"][status] = stats["end_status"].get(status, 0) + 1
            bar.update(1)
            bar.set_postfix(frames=stats["frames_recorded"])
    except KeyboardInterrupt:
        bar.close()
        logger.warning(
            f"interrupted: {len(finished_episodes(out_dir))} finished episodes are kept in {out_dir}; "
            "run the same command again to record the rest"
        )
        raise
    bar.close()
    stats["wall_s"] = time.perf_counter() - start
    return stats


def _run(jobs, workers: int, work=_record_and_write):
    """Results of `work(job)` for every job, in completion order, on `workers` processes."""
    if workers <= 1:
        for job in jobs:
            yield work(job)
        return
    with worker_pool(workers, maxtasksperchild=8) as pool:
        try:
            yield from pool.imap_unordered(work, jobs)
        except BaseException:
            pool.terminate()
            raise


def _progress_bar(total: int, enabled: bool, desc: str = "collect"):

    return tqdm(total=total, unit="episode", desc=desc, disable=not enabled, file=sys.stderr)


SESSION_KINDS = ("overtake", "recovery", "laps", "dart")


def composition(dataset) -> dict[str, float]:
    """Share of recorded (gated) frames by session kind, from each episode's plan item."""

    kinds = {}
    for episode, attrs in dataset.episode_attrs.items():
        item = attrs.get("config", {}).get("item", {})
        kinds[episode] = item.get("kind", "unknown")
    gated = dataset.gate
    total = int(gated.sum())
    shares = {}
    for kind in sorted(set(kinds.values())):
        episodes = [e for e, k in kinds.items() if k == kind]
        frames = int((gated & np.isin(dataset.episode_id, episodes)).sum())
        shares[kind] = frames / total if total else 0.0
    return shares
