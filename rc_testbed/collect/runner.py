"""`rc-testbed collect`: record a dataset with worker processes or a Ray cluster, resumably.

Each episode is one job (`rc_testbed.backends`): a worker records it and encodes its
HDF5 file in memory; this process, which holds the dataset's lock, writes the bytes
atomically as results arrive. So a killed collection keeps every finished episode,
running the same command again skips them and records only the rest, and a worker
(or Ray node) that dies leaves no partial file. Local workers are `spawn`ed processes
(a forked GL context is not safe), each with its own EGL context.
"""

from __future__ import annotations

import logging
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from rc_testbed.backends import Backend, run_jobs
from rc_testbed.collect.episode import CollectConfig, record_episode
from rc_testbed.collect.plan import get_plan, schedule
from rc_testbed.data import DatasetError, encode_episode, finished_episodes, init_dataset, write_episode_file
from rc_testbed.data.episodes import NUMBERING_VERSION, dataset_numbering, max_episodes
from rc_testbed.data.lock import DatasetLock

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class EncodedEpisode:
    """What an episode job returns: the episode's file bytes and what the progress bar shows."""

    index: int
    payload: bytes
    frames: int
    end_status: str


def encode(index: int, cars, state, attrs) -> EncodedEpisode:
    payload = encode_episode(index, cars, state, attrs)
    return EncodedEpisode(index, payload, sum(len(c["gate"]) for c in cars), attrs["end_status"])


def _record(job, shared) -> EncodedEpisode:
    config, item, index = job
    # One process per core already: keep each from oversubscribing the CPU.
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    cars, state, attrs = record_episode(item, index, config)
    return encode(index, cars, state, attrs)


def collect(
    out_dir, config: CollectConfig, workers: int = 1, progress: bool = True, backend: Backend | None = None
) -> dict:
    """Record `config.episodes` episodes into `out_dir` (resuming); returns run statistics.

    `backend` says where the episodes run (default: `workers` local processes).
    """
    out_dir = Path(out_dir)
    backend = backend or Backend(workers=workers)
    plan = get_plan(config.plan)
    with DatasetLock(out_dir):
        meta = {"config": config.to_dict(), "seed": config.seed, "plan": [i.to_dict() for i in plan]}
        stored = init_dataset(out_dir, {**meta, "numbering": NUMBERING_VERSION})
        limit = max_episodes(0, dataset_numbering(stored))
        if config.episodes > limit:
            raise DatasetError(
                f"{out_dir} holds at most {limit} collected episodes (its episode numbering dates from before "
                f"rc_testbed's numbering {NUMBERING_VERSION}); collect the rest into a new folder"
            )
        order = schedule(plan, config.episodes)  # prefix-stable: growing a dataset keeps episodes 0..n-1
        done = finished_episodes(out_dir)
        jobs = [(config, plan[order[i]], i) for i in range(config.episodes) if i not in done]
        stats = run_episode_jobs(out_dir, jobs, backend, _record, "collect", progress)
    stats["episodes_skipped"] = len(done & set(range(config.episodes)))
    stats["sim_s"] = stats["episodes_recorded"] * config.episode_seconds
    return stats


def run_episode_jobs(out_dir, jobs, backend: Backend, work, desc: str, progress: bool, shared: Any = None) -> dict:
    """Run episode jobs (`work(job, shared) -> EncodedEpisode`), writing each episode as it arrives.

    Returns statistics. Ctrl-C cancels the rest; every episode written before it stays on disk.
    """
    stats: dict[str, Any] = {"episodes_recorded": 0, "frames_recorded": 0, "wall_s": 0.0, "end_status": {}}
    if not jobs:
        return stats
    bar = _progress_bar(len(jobs), progress, desc)
    start = time.perf_counter()
    try:
        for episode in run_jobs(work, jobs, backend, shared):
            write_episode_file(out_dir, episode.index, episode.payload)
            stats["episodes_recorded"] += 1
            stats["frames_recorded"] += episode.frames
            stats["end_status"][episode.end_status] = stats["end_status"].get(episode.end_status, 0) + 1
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
