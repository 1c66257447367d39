"""A multi-seed DQN sweep: one training run per seed, scored with the baselines on the same held-out episodes.

    SWEEP/sweep.json          the SweepConfig (with the DQNConfig every seed shares)
    SWEEP/seed_<k>/           a `dqn train` run folder, plus heldout.json (its scored checkpoint)
    SWEEP/results.json        report.build_results: IQMs with 95 % CIs, per-seed median/mean
    SWEEP/results.md          the same as a markdown table
    SWEEP/results_final.*, results_best.*   the same per checkpoint choice (results.* is the latest)
    SWEEP/curve.png, curve.json   the greedy evaluation curve: IQM and CI across seeds per frame

Resumable: a seed whose run finished (summary.json, final.pt, same config) is not
trained again, and one already scored on the same held-out settings is not scored
again; an unfinished seed folder is trained afresh. Which checkpoint is scored is
`checkpoint`: "final", or "best", the checkpoint (ckpt_*.pt or final.pt) with the
highest mean distance on validation episodes whose seeds are disjoint from the
held-out ones, so the held-out episodes never choose.
"""

from __future__ import annotations

import csv
import dataclasses
import json
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from multiprocessing import get_context
from pathlib import Path

import numpy as np
import torch

from rc_testbed.atomic import write_json_atomic
from rc_testbed.config import from_dict
from rc_testbed.dqn.agent import DQNAgent, DQNConfig, GreedyPolicy
from rc_testbed.dqn.baselines import RandomPolicy, rule_action, score_policies
from rc_testbed.dqn.report import build_results, markdown_table, score_runs
from rc_testbed.dqn.scores import confidence_interval
from rc_testbed.dqn.train import train

CHECKPOINT_CHOICES = ("final", "best")


class SweepMismatch(ValueError):
    """A sweep folder (or a seed's run in it) made with other training settings."""


@dataclass(frozen=True)
class SweepConfig:
    """A sweep's settings; saved as sweep.json."""

    seeds: int = 5  # training seeds first_seed, first_seed + 1, ...
    first_seed: int = 0
    workers: int = 2  # training processes at a time
    checkpoint: str = "final"  # "final", or "best" on the validation episodes
    # Held-out episodes, seeds episode_seed ..: 100, as one set of 20 against another moved the rule's
    # IQM by 11 m and turned a 3-of-5 verdict (20 episodes) into 1 of 5 (100; README).
    episodes: int = 100
    episode_seed: int = 20_000
    validation_episodes: int = 10  # only for checkpoint="best"
    validation_seed: int = 30_000
    time_limit_s: float = 30.0  # per held-out / validation episode; distance is censored there
    bootstrap_reps: int = 2000
    dqn: DQNConfig = field(default_factory=DQNConfig)  # every seed's settings, `seed` aside

    def __post_init__(self):
        if isinstance(self.dqn, dict):
            object.__setattr__(self, "dqn", DQNConfig.from_dict(self.dqn))
        if self.checkpoint not in CHECKPOINT_CHOICES:
            raise ValueError(f"checkpoint must be one of {CHECKPOINT_CHOICES}, got {self.checkpoint!r}")
        if self.seeds < 1 or self.workers < 1 or self.episodes < 1 or self.validation_episodes < 1:
            raise ValueError("seeds, workers, episodes and validation_episodes must be >= 1")
        held = range(self.episode_seed, self.episode_seed + self.episodes)
        val = range(self.validation_seed, self.validation_seed + self.validation_episodes)
        if set(held) & set(val):
            raise ValueError(
                f"validation seeds {val.start}..{val.stop - 1} overlap the held-out seeds {held.start}..{held.stop - 1}"
            )

    @property
    def heldout_seeds(self) -> range:
        return range(self.episode_seed, self.episode_seed + self.episodes)

    @property
    def validation_seeds(self) -> range:
        return range(self.validation_seed, self.validation_seed + self.validation_episodes)

    def run_config(self, seed: int) -> DQNConfig:
        return dataclasses.replace(self.dqn, seed=seed)

    def to_dict(self) -> dict:
        out = dataclasses.asdict(self)
        out["dqn"] = self.dqn.to_dict()
        return out

    @classmethod
    def from_dict(cls, data: dict) -> SweepConfig:
        return from_dict(cls, {**data, "dqn": DQNConfig.from_dict(data["dqn"])})

    def scoring_key(self) -> dict:
        """What a seed's held-out score depends on besides its run: rescored when this changes."""
        keys = ("checkpoint", "episodes", "episode_seed", "validation_episodes", "validation_seed", "time_limit_s")
        return {k: getattr(self, k) for k in keys}


def run_finished(run_dir: Path, config: DQNConfig) -> bool:
    """True for a finished `dqn train` run of exactly `config`; ValueError for one of other settings."""
    summary, final, saved = run_dir / "summary.json", run_dir / "final.pt", run_dir / "config.json"
    if not (summary.exists() and final.exists() and saved.exists()):
        return False
    if json.loads(summary.read_text()).get("interrupted", True):
        return False
    if DQNConfig.from_dict(json.loads(saved.read_text())).to_dict() != config.to_dict():
        raise SweepMismatch(f"{run_dir} holds a finished run with other settings: give a new sweep folder")
    return True


def _policy(path: Path) -> GreedyPolicy:
    return GreedyPolicy(DQNAgent.load(path))


def choose_checkpoint(run_dir: Path, sweep: SweepConfig) -> tuple[Path, dict]:
    """The checkpoint to score and how it was chosen (validation means per checkpoint for "best")."""
    final = run_dir / "final.pt"
    if sweep.checkpoint == "final":
        return final, {"rule": "final"}
    candidates = sorted(run_dir.glob("ckpt_*.pt")) + [final]
    policies = {p.name: _policy(p) for p in candidates}
    scores = score_policies(
        policies, sweep.validation_seeds, task_kwargs=sweep.dqn.task_kwargs, time_limit_s=sweep.time_limit_s
    )
    means = {name: float(s.distances.mean()) for name, s in scores.items()}
    best = max(means, key=lambda name: means[name])  # ties: the earliest
    return run_dir / best, {"rule": "best mean distance on the validation episodes", "validation_mean_m": means}


def train_and_score(sweep: SweepConfig, seed: int, run_dir: Path, log=print) -> dict:
    """Train seed `seed` into run_dir unless finished, then score its chosen checkpoint (cached in heldout.json)."""
    torch.set_num_threads(1)  # a worker per core
    config = sweep.run_config(seed)
    if run_finished(run_dir, config):
        log(f"seed {seed}: finished run in {run_dir}, not trained again")
    else:
        for stale in list(run_dir.glob("*.pt")) + list(run_dir.glob("*.csv")) + [run_dir / "heldout.json"]:
            stale.unlink(missing_ok=True)
        summary = train(config, run_dir, log=lambda line: log(f"seed {seed}: {line}"))
        if summary["interrupted"]:
            # train() keeps a Ctrl-C'd run (interrupted.pt); the sweep stops with it rather than
            # score a half-trained seed and go on to the next. Run again, it trains this seed afresh.
            raise KeyboardInterrupt
    cached = run_dir / "heldout.json"
    if cached.exists():
        record = json.loads(cached.read_text())
        if record.get("scoring") == sweep.scoring_key():
            return record
    checkpoint, chosen = choose_checkpoint(run_dir, sweep)
    rows = score_runs({"dqn": [_policy(checkpoint)]}, sweep.heldout_seeds, sweep.dqn.task_kwargs, sweep.time_limit_s)[
        "dqn"
    ][0]
    record = {"seed": seed, "checkpoint": checkpoint.name, "chosen": chosen, "scoring": sweep.scoring_key(), **rows}
    write_json_atomic(cached, record)
    return record


def _job(args) -> dict:
    sweep_dict, seed, run_dir = args
    return train_and_score(SweepConfig.from_dict(sweep_dict), seed, Path(run_dir))


def run_sweep(sweep: SweepConfig, out_dir, log=print) -> dict:
    """Train and score every seed (`workers` at a time), score the baselines, write the results."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    saved = out / "sweep.json"
    if saved.exists():
        old = SweepConfig.from_dict(json.loads(saved.read_text()))
        if old.dqn.to_dict() != sweep.dqn.to_dict():
            raise SweepMismatch(f"{out} holds a sweep with other training settings: give a new sweep folder")
    write_json_atomic(saved, sweep.to_dict())
    seeds = list(range(sweep.first_seed, sweep.first_seed + sweep.seeds))
    jobs = [(sweep.to_dict(), seed, str(out / f"seed_{seed}")) for seed in seeds]
    if sweep.workers == 1:
        records = [train_and_score(sweep, seed, out / f"seed_{seed}", log) for seed in seeds]
    else:
        with ProcessPoolExecutor(min(sweep.workers, len(jobs)), mp_context=get_context("spawn")) as pool:
            records = list(pool.map(_job, jobs))
    baselines = score_runs(
        {"rule": [rule_action], "random": [RandomPolicy()]},
        sweep.heldout_seeds,
        sweep.dqn.task_kwargs,
        sweep.time_limit_s,
    )
    rows = {"dqn": [{k: r[k] for k in ("distance_m", "time_s", "status")} for r in records], **baselines}
    labels = {"dqn": [f"seed {r['seed']}: {r['checkpoint']}" for r in records], "rule": ["rule"], "random": ["random"]}
    results = build_results(rows, labels, sweep.bootstrap_reps)
    held = sweep.heldout_seeds
    chosen = (
        "final.pt"
        if sweep.checkpoint == "final"
        else (
            f"best mean distance on validation seeds {sweep.validation_seeds.start}..{sweep.validation_seeds.stop - 1}"
        )
    )
    results["settings"] = {
        "checkpoint": chosen,
        "heldout_seeds": [held.start, held.stop - 1],
        "time_limit_s": sweep.time_limit_s,
        "training_seeds": seeds,
        "frames": sweep.dqn.frames,
    }
    header = (
        f"arena/obstacle_avoid, {sweep.seeds} training seeds x {sweep.dqn.frames:,} frames, checkpoint: {chosen}; "
        f"held-out episode seeds {held.start}..{held.stop - 1}, {sweep.time_limit_s:g} s each"
    )
    # results.* is the latest scoring; results_<checkpoint>.* keeps each choice, so scoring the
    # best checkpoints after the final ones (or back) never drops the other's table.
    for stem in ("results", f"results_{sweep.checkpoint}"):
        write_json_atomic(out / f"{stem}.json", results)
        (out / f"{stem}.md").write_text(markdown_table(results, header))
    curve = learning_curve([out / f"seed_{s}" for s in seeds], sweep.bootstrap_reps)
    write_json_atomic(out / "curve.json", curve)
    try:
        from rc_testbed.dqn.plots import plot_curve  # noqa: PLC0415 - matplotlib only for the plots

        plot_curve(curve, out / "curve.png")
    except Exception as error:  # the JSON is the record
        log(f"plotting failed: {error}")
    log(markdown_table(results, header))
    return results


def learning_curve(run_dirs: list[Path], reps: int = 2000) -> dict:
    """Per evaluation frame: IQM and 95 % CI of greedy distance over seeds x evaluation episodes.

    Runs without eval_episodes.csv (trained before it was written) are left out and listed.
    An evaluation runs at the first frame at or past each multiple of `eval_every` (past it
    when a step adds several frames: 8 copies, or held actions), so evaluations are matched
    across runs by that multiple, which is the frame a point reports.
    """
    per_run: list[dict[int, list[float]]] = []
    used, missing = [], []
    for run_dir in run_dirs:
        by_frame: dict[int, list[float]] = {}
        path = run_dir / "eval_episodes.csv"
        if not path.exists():
            missing.append(str(run_dir))
            continue
        every = _eval_every(run_dir)
        with open(path, newline="") as handle:
            for row in csv.DictReader(handle):
                due = int(row["frame"]) // every * every
                by_frame.setdefault(due, []).append(float(row["distance_m"]))
        per_run.append(by_frame)
        used.append(str(run_dir))
    frames = sorted(set.intersection(*(set(r) for r in per_run))) if per_run else []
    points = []
    for frame in frames:
        matrix = np.array([r[frame] for r in per_run])  # (runs, eval episodes)
        point, low, high = confidence_interval(matrix, reps=reps)
        points.append(
            {"frame": frame, "iqm_m": point, "ci_m": [low, high], "per_run_median_m": list(np.median(matrix, 1))}
        )
    return {"runs": used, "left_out": missing, "points": points}


def _eval_every(run_dir: Path) -> int:
    """The run's evaluation interval (frames), from its config.json (today's default if unreadable)."""
    try:
        return int(json.loads((run_dir / "config.json").read_text())["eval_every"])
    except (OSError, ValueError, KeyError, TypeError):
        return DQNConfig().eval_every
