"""`rc-testbed evaluate`: closed-loop trials on held-out seeds, scored like the paper's Table II.

Trial k of an evaluation with `--seed s` runs the task with the episode seed
1,000,000 + 1000 s + k: collection seeds are all below 1,000,000
(data.episodes.MAX_COLLECTION_SEED), so no trial repeats a training episode.
An overtake trial lasts `trial_seconds` (default 12 s: the approach, the pass and
several seconds of driving after it); a lane-keep trial is one full lap.

Every car drives through the vehicle interface (world/interface.py): the paper's
car by default (`interface="paper"`, about 38 ms from the frame to the wheels, a
slew-limited servo, a hobby ESC); `latency_ms` sets its mean total delay and
`interface="ideal"` removes every delay and actuator model. `task_kwargs` are
further suite keywords (e.g. `{"randomization": "appearance"}`).
"""

from __future__ import annotations

import hashlib
import os
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from rc_testbed import suite
from rc_testbed.atomic import remove_stale_temporaries, write_atomic, write_json_atomic, write_text_atomic
from rc_testbed.backends import Backend, ShippedFile, run_jobs
from rc_testbed.data.episodes import EVALUATION_SEED_END, MAX_COLLECTION_SEED
from rc_testbed.deploy.loop import run_episode, timing_summary
from rc_testbed.deploy.metrics import trial_scores
from rc_testbed.deploy.policies import cached_policy, load_policy, resolve_checkpoint
from rc_testbed.world.interface import get_profile

RESULTS_SCHEMA_VERSION = 1
RESULT_KEYS = (
    "schema_version",
    "task",
    "policy",
    "trials",
    "successful_overtakes",
    "successes",
    "collisions",
    "off_track",
    "top_speed_kmh",
    "lane_departures",
    "mean_abs_cross_track_m",
    "laps",
    "lap_times_s",
    "status_counts",
    "per_trial",
    "timing",
    "config",
    "vehicle_interface",
    "policy_file",
)
# The paper's Table II (20 autonomous laps each).
PAPER_TABLE_II: dict[str, dict[str, Any]] = {
    "overtake_straight": {"case": "A (straight)", "successful": 19, "collisions": 1, "top_speed_kmh": 24},
    "overtake_corner": {"case": "B (corner)", "successful": 16, "collisions": 4, "top_speed_kmh": 24},
}


@dataclass(frozen=True)
class EvalConfig:
    """How an evaluation runs; saved in results.json."""

    task: str = "overtake_straight"
    trials: int = 20
    seed: int = 0
    trial_seconds: float = 12.0
    interface: str = "paper"  # vehicle-interface profile (world/interface.py PROFILES)
    latency_ms: float | None = None  # None: the profile's own mean camera-to-wheel delay
    compute_ms: float | None = None  # policy compute time in the chain; None: the profile's (12 ms)
    task_kwargs: dict = field(default_factory=dict)  # further suite keywords, applied last
    realtime: bool = False
    video_trial: int | None = 0  # which trial gets an MP4 (None: none)
    device: str = "cpu"
    workers: int = 1  # processes running trials at once (scores do not depend on it)

    def __post_init__(self):
        if self.trials < 1:
            raise ValueError(f"trials must be >= 1, got {self.trials}")
        trial_seed(self.seed, self.trials - 1)  # in the held-out range, or a ValueError now
        for name in ("latency_ms", "compute_ms"):
            value = getattr(self, name)
            if value is not None and not (np.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {value}")

    def to_dict(self) -> dict:
        return asdict(self)


def trial_seed(seed: int, trial: int) -> int:
    """Seed of trial `trial` of evaluation seed set `seed`: in [MAX_COLLECTION_SEED, EVALUATION_SEED_END)."""
    if not 0 <= trial < 1000:
        raise ValueError(f"at most 1000 trials per evaluation seed, got trial {trial}")
    if not 0 <= seed < (EVALUATION_SEED_END - MAX_COLLECTION_SEED) // 1000:
        raise ValueError(f"evaluation seed must be in [0, 1000), got {seed}")
    return MAX_COLLECTION_SEED + 1000 * seed + trial


def task_kwargs(config: EvalConfig, needs_pixels: bool) -> dict:
    kind = suite.SCENARIOS[("track", config.task)]["kind"]
    kwargs = {"pixels": needs_pixels, "interface": config.interface}
    if config.compute_ms is not None:
        base = get_profile(config.interface)
        compute_s = config.compute_ms / 1000.0
        kwargs["interface"] = {
            "base": config.interface,
            "compute_s": compute_s,
            "compute_jitter_s": min(base.compute_jitter_s, compute_s),
        }
    if config.latency_ms is not None:
        kwargs["latency_s"] = config.latency_ms / 1000.0
    if kind == "overtake":
        kwargs.update(end_on_overtake=False, time_limit_s=config.trial_seconds)
    else:
        kwargs.update(laps=1, time_limit_s=max(config.trial_seconds, 30.0), start_speed_mps=3.0)
    return {**kwargs, **config.task_kwargs}


def evaluate(
    policy_spec: str,
    config: EvalConfig,
    out_dir,
    progress: bool = True,
    policy=None,
    backend: Backend | None = None,
) -> dict:
    """Run the trials, write results.json, table.md, trajectories.png (and a video); return the results.

    The trials run on `backend` (default: `config.workers` local processes; with one
    worker, in this process); a checkpoint is sent to the workers once. A `policy`
    object given here always runs in this process. The scores do not depend on where
    the trials ran.
    """
    run = EvalRun(policy_spec, config, Path(out_dir))
    return evaluate_many([run], progress, backend, policy=policy, desc=f"evaluate {config.task}")[0]


@dataclass(frozen=True)
class EvalRun:
    """One evaluation of a set run together: a policy spec, its config and its output folder."""

    policy_spec: str
    config: EvalConfig
    out_dir: Path


def evaluate_many(
    runs: list[EvalRun],
    progress: bool = True,
    backend: Backend | None = None,
    policy=None,
    on_finished: Callable[[int, dict], None] | None = None,
    desc: str = "evaluate",
) -> list[dict]:
    """Every run's trials as one set of jobs (workers stay busy across runs); returns each run's results.

    A run's files are written as soon as its last trial is in, and `on_finished(i, results)`
    is called then, so an interrupted set keeps every finished run. `backend` defaults to
    the first config's `workers` local processes; every distinct checkpoint is sent to the
    workers once for the whole set. A `policy` object drives every run, in this process.
    """
    if not runs:
        return []
    backend = backend or Backend(workers=runs[0].config.workers)
    total = sum(run.config.trials for run in runs)
    for run in runs:
        run.out_dir.mkdir(parents=True, exist_ok=True)
        remove_stale_temporaries(run.out_dir)  # what a killed run left half-written
    in_process = policy is not None or (backend.kind == "local" and (backend.workers <= 1 or total == 1))
    # Policies are loaded (or read for shipping) before the bar: a bad spec is one clean line.
    specs = sorted({run.policy_spec for run in runs})
    loaded: dict[str, Any] = {}
    shipped: dict[str, ShippedFile] = {}
    if in_process:
        devices = {run.policy_spec: run.config.device for run in runs}
        loaded = {spec: policy or load_policy(spec, device=devices[spec]) for spec in specs}
    else:
        shipped = {spec: ShippedFile.read(resolve_checkpoint(spec)) for spec in specs if spec != "expert"}
    bar = tqdm(total=total, desc=desc, disable=not progress, file=sys.stderr)
    outcomes: list[dict[int, TrialOutcome]] = [{} for _ in runs]
    results: list[dict | None] = [None] * len(runs)

    def arrived(outcome: TrialOutcome) -> None:
        run = runs[outcome.run]
        _write_trial_video(run.out_dir, outcome)
        outcomes[outcome.run][outcome.trial] = outcome
        bar.update(1)
        if len(outcomes[outcome.run]) == run.config.trials:
            finished = results[outcome.run] = _finish(run, outcomes[outcome.run])
            outcomes[outcome.run] = {}  # traces are large: keep only the results
            if on_finished is not None:
                on_finished(outcome.run, finished)

    try:
        if in_process:
            for i, run in enumerate(runs):
                for trial in range(run.config.trials):
                    outcome = run_trial(loaded[run.policy_spec], run.config, trial)
                    outcome.run = i
                    arrived(outcome)
        else:
            jobs = [(i, run.policy_spec, run.config, k) for i, run in enumerate(runs) for k in range(run.config.trials)]
            # Workers are kept for the whole set: each would load the network again when replaced.
            for outcome in run_jobs(_trial_job, jobs, backend, shipped, recycle_after=None):
                arrived(outcome)
    finally:
        bar.close()
    return [r for r in results if r is not None]


def _finish(run: EvalRun, outcomes: dict[int, TrialOutcome]) -> dict:
    """Aggregate a run's trials and write its results.json, table.md and trajectories.png."""
    config, out_dir = run.config, run.out_dir
    is_overtake = suite.SCENARIOS[("track", config.task)]["kind"] == "overtake"
    ordered = [outcomes[trial] for trial in range(config.trials)]
    rows = [outcome.row for outcome in ordered]
    traces = [outcome.trace for outcome in ordered]
    track, name = ordered[-1].track, ordered[-1].policy_name
    results = aggregate(rows, config, name, is_overtake, timing_summary(traces))
    # The resolved chain (profile, delay override, compute time) the trials drove through, before
    # any per-episode randomisation of it.
    nominal = suite.make_config("track", config.task, task_kwargs(config, needs_pixels=False)).common.interface
    results["vehicle_interface"] = {**nominal.to_dict(), "mean_delay_ms": 1000 * nominal.mean_delay_s()}
    results["policy_file"] = policy_file_identity(run.policy_spec)
    # Atomic: a run killed while writing leaves no half-written results for a resume to trip on.
    write_text_atomic(out_dir / "table.md", markdown_table([results]))
    write_json_atomic(out_dir / "results.json", results)
    from rc_testbed.deploy.plots import plot_trajectories  # noqa: PLC0415 - matplotlib only when a plot is drawn

    plot_trajectories(
        track,
        [np.asarray(t.poses) for t in traces],
        [r["status"] for r in rows],
        out_dir / "trajectories.png",
        title=f"{results['policy']} on {config.task}",
    )
    return results


@dataclass
class TrialOutcome:
    """One trial's results row, its trace (no video frames), the track, the policy's name, its video's bytes."""

    trial: int
    row: dict
    trace: Any
    track: Any
    policy_name: str
    video: bytes | None = None
    run: int = 0  # which run of an `evaluate_many` set


def run_trial(policy, config: EvalConfig, trial: int) -> TrialOutcome:
    """One trial. Its video (for `config.video_trial`) comes back as MP4 bytes for the caller to write."""
    is_overtake = suite.SCENARIOS[("track", config.task)]["kind"] == "overtake"
    kwargs = task_kwargs(config, policy.needs_pixels or config.video_trial is not None)
    env = suite.load("track", config.task, task_kwargs={"random": trial_seed(config.seed, trial), **kwargs})
    try:
        recorder = None
        if trial == config.video_trial:
            from rc_testbed.deploy.video import FrameRecorder  # noqa: PLC0415 - video (an extra renderer) only when asked

            recorder = FrameRecorder(env)
        trace = run_episode(env, policy, realtime=config.realtime, video=recorder)
        passed = bool(getattr(env.task, "passed", False)) if is_overtake else None
        row = trial_scores(env.physics.track, trace, env.task.status, passed, is_overtake)
        row["seed"] = trial_seed(config.seed, trial)
        video = None
        if recorder is not None:
            recorder.close()
            from rc_testbed.deploy.video import encode_video  # noqa: PLC0415 - video (imageio, ffmpeg) only when asked

            video = encode_video(trace.frames)
            row["video"] = video_name(trial)
            trace.frames.clear()
        name = getattr(policy, "name", "policy")
        return TrialOutcome(trial, row, trace, env.physics.track, name, video)
    finally:
        env.close()


def video_name(trial: int) -> str:
    return f"trial_{trial:02d}.mp4"


def _write_trial_video(out_dir: Path, outcome: TrialOutcome) -> None:
    if outcome.video is not None:
        payload = outcome.video
        write_atomic(out_dir / video_name(outcome.trial), lambda tmp: Path(tmp).write_bytes(payload))
        outcome.video = None


def _trial_job(job, shipped: dict[str, ShippedFile]) -> TrialOutcome:

    os.environ.setdefault("OMP_NUM_THREADS", "1")
    run, spec, config, trial = job
    local_spec = str(shipped[spec].local_path()) if spec in shipped else spec
    outcome = run_trial(cached_policy(local_spec, device=config.device), config, trial)
    outcome.run = run
    return outcome


def aggregate(
    rows: list[dict], config: EvalConfig, policy_name: str, is_overtake: bool, timing: dict | None = None
) -> dict:
    statuses: dict[str, int] = {}
    for row in rows:
        statuses[row["status"]] = statuses.get(row["status"], 0) + 1
    return {
        "schema_version": RESULTS_SCHEMA_VERSION,
        "task": config.task,
        "policy": policy_name,
        "trials": len(rows),
        "successful_overtakes": sum(r["success"] for r in rows) if is_overtake else None,
        "successes": sum(r["success"] for r in rows),
        "collisions": sum(r["collision"] for r in rows),
        "off_track": sum(r["off_track"] for r in rows),
        "top_speed_kmh": max((r["top_speed_kmh"] for r in rows), default=0.0),
        "lane_departures": sum(r["lane_departures"] for r in rows),
        "mean_abs_cross_track_m": float(np.mean([r["mean_abs_cross_track_m"] for r in rows])) if rows else 0.0,
        "laps": float(sum(r["laps"] for r in rows)),
        "lap_times_s": [t for r in rows for t in r["lap_times_s"]],
        "status_counts": statuses,
        "per_trial": rows,
        "timing": timing or {},
        "config": config.to_dict(),
    }


def markdown_table(results: list[dict]) -> str:
    """Table II form: successful overtakes out of N, collisions, top speed, plus our extra columns."""
    header = (
        "| task | policy | successes / trials | collisions | top speed (km/h) | lane departures "
        "| mean abs cross-track (m) | laps | statuses | paper (success / collisions / km/h) |"
    )
    lines = [header, "|" + "---|" * 10]
    for r in results:
        paper = PAPER_TABLE_II.get(r["task"])
        paper_text = f"{paper['successful']}/20, {paper['collisions']}, {paper['top_speed_kmh']}" if paper else "-"
        statuses = ", ".join(f"{k} {v}" for k, v in sorted(r["status_counts"].items()))
        lines.append(
            f"| {r['task']} | {r['policy']} | {r['successes']}/{r['trials']} | {r['collisions']} "
            f"| {r['top_speed_kmh']:.1f} | {r['lane_departures']} | {r['mean_abs_cross_track_m']:.3f} "
            f"| {r['laps']:.1f} | {statuses} | {paper_text} |"
        )
    return "\n".join(lines) + "\n"


def measured_compute_ms(policy, image_size: int = 160, calls: int = 30) -> float:
    """Median wall time (ms) of one `act` of a camera policy on this machine, on a synthetic frame."""

    frame = np.random.default_rng(0).integers(0, 255, (image_size, image_size, 3), dtype=np.uint8)
    policy.reset()
    times = []
    for _ in range(calls):
        start = time.perf_counter()
        policy.act({"fisheye": frame}, None)
        times.append(1000 * (time.perf_counter() - start))
    return float(np.median(times[5:]))  # the first calls warm caches up


def policy_file_identity(policy_spec: str) -> dict | None:
    """Path and SHA-256 of a checkpoint policy (None for the expert): a resume can tell a retrained file."""

    path = Path(policy_spec)
    if policy_spec == "expert" or not path.is_file():
        return None
    return {"path": str(path), "sha256": hashlib.sha256(path.read_bytes()).hexdigest()}
