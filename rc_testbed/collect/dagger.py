"""`rc-testbed dagger`: one DAgger round on a dataset (Ross, Gordon and Bagnell, 2011).

A trained camera policy drives the ego from its own fisheye; the scripted expert
rides along and labels every frame with what it would have done from that state
(the clean lane keeper, or the overtaking driver with its phases). With
probability `beta` per control step the expert's command is executed instead of
the learner's, which keeps a weak first learner on the track long enough to
visit the states it drifts into. The episodes are appended to the dataset the
learner was trained on, so `rc-testbed train --data DS` then trains on the
aggregate, as DAgger prescribes.

Episode indices of round r follow `data.episodes.dagger_episode_index` (apart from
every collection episode and every other round's) and seeds `data.episodes.episode_seed`
(apart from the held-out evaluation seeds). Each episode records its round,
beta and the learner checkpoint (path, training epoch) in its attributes; the
round's settings are added to dataset.json under "dagger_rounds". A round resumes
per episode, like `collect`.
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from rc_testbed import suite
from rc_testbed.backends import Backend, ShippedFile
from rc_testbed.collect.episode import (
    CollectConfig,
    drive_episode,
    driver_names,
    episode_attrs,
    make_drivers,
    scenario,
)
from rc_testbed.collect.plan import PlanItem, get_plan, schedule
from rc_testbed.collect.runner import EncodedEpisode, encode, run_episode_jobs
from rc_testbed.config import from_dict
from rc_testbed.data import DatasetError, finished_episodes, init_dataset
from rc_testbed.data.episodes import (
    EPISODES_PER_SOURCE,
    MAX_ROUNDS,
    dagger_episode_index,
    dataset_numbering,
    episode_seed,
    is_collected,
    max_episodes,
    max_rounds,
)
from rc_testbed.data.lock import DatasetLock
from rc_testbed.data.writer import config_differences, update_meta
from rc_testbed.drivers.dagger import DaggerMix
from rc_testbed.policy.checkpoint import load_checkpoint
from rc_testbed.policy.inference import cached_driving_policy


@dataclass(frozen=True)
class DaggerConfig:
    """One DAgger round; saved in dataset.json and in every episode it records."""

    learner: str  # checkpoint of the policy that drives (rc-testbed train's best.pt)
    round: int = 1
    episodes: int = 40
    beta: float = 0.3  # probability per control step that the expert's command is executed
    # Which scenarios the learner drives (collect.plan.PLANS). The overtaking scenarios
    # hold lane keeping too: a 12 s episode is ~3 s of overtake and ~9 s of laps.
    plan: str = "overtake"
    episode_seconds: float = 12.0
    # None: drive under the dataset's own vehicle interface (collect's, the paper's car by
    # default), so the learner meets the delay it will be deployed with.
    interface: str | None = None
    latency_ms: float | None = None
    task_kwargs: dict = field(default_factory=dict)  # further suite keywords, applied last

    def __post_init__(self):
        if not 1 <= self.round <= MAX_ROUNDS:
            raise ValueError(f"round must be in [1, {MAX_ROUNDS}], got {self.round}")
        if not 1 <= self.episodes <= EPISODES_PER_SOURCE:
            raise ValueError(f"episodes per round must be in [1, {EPISODES_PER_SOURCE}], got {self.episodes}")
        if not 0.0 <= self.beta <= 1.0:
            raise ValueError(f"beta must be in [0, 1], got {self.beta}")
        get_plan(self.plan)

    def to_dict(self) -> dict:
        return asdict(self)


class PixelLearner:
    """A camera policy (rc_testbed.policy.inference.DrivingPolicy) as a DAgger learner.

    The episode loop hands it the ego's frame with `observe` before every `act`;
    it runs the network once per frame, so its frame stack stays at 25 Hz.
    """

    def __init__(self, policy):
        self.policy = policy
        self._frame = None

    def reset(self) -> None:
        self.policy.reset()
        self._frame = None

    def observe(self, frame: np.ndarray) -> None:
        self._frame = frame

    def __call__(self, ego, others, time_s: float) -> tuple[float, float]:
        if self._frame is None:
            raise RuntimeError("PixelLearner.observe(frame) must be called before each act")
        steering, throttle = self.policy.act(self._frame)
        self._frame = None
        return float(steering), float(throttle)


def round_collect_config(collect_config: CollectConfig, config: DaggerConfig) -> CollectConfig:
    """The collection settings a round's episodes run with: the dataset's, then the round's overrides."""
    overrides = {
        "episode_seconds": config.episode_seconds,
        "task_kwargs": {**collect_config.task_kwargs, **config.task_kwargs},
    }
    if config.interface is not None:
        overrides.update(interface=config.interface, latency_ms=config.latency_ms)
    elif config.latency_ms is not None:
        overrides.update(latency_ms=config.latency_ms)
    return CollectConfig(**{**collect_config.to_dict(), **overrides})


def record_dagger_episode(
    item: PlanItem, k: int, collect_config: CollectConfig, config: DaggerConfig, learner_path=None
):
    """Drive the k-th episode of the round with the learner (mixed with the expert); returns (cars, state, attrs).

    `learner_path`: where this process reads the learner (default `config.learner`; a
    worker on another machine gets a shipped copy).
    """
    seed = episode_seed(collect_config.seed, k, source=config.round)
    rng = np.random.default_rng(seed)
    episode_config = round_collect_config(collect_config, config)
    kwargs, spec = scenario(item, episode_config, rng)
    env = suite.load("track", item.task, task_kwargs={"random": seed, **kwargs})
    try:
        drivers = make_drivers(item, spec, env, episode_config, clean=True)
        learner = PixelLearner(cached_driving_policy(learner_path or config.learner))
        drivers[0] = DaggerMix(learner, drivers[0], config.beta)
        for driver in drivers:
            driver.reset(np.random.default_rng(rng.integers(2**31)))
        cars, state = drive_episode(env, drivers)
        name = f"dagger_{item.name}"
        attrs = episode_attrs(
            env,
            seed,
            {**item.to_dict(), "name": name, "kind": "dagger"},
            episode_config,
            kwargs,
            spec,
            drivers=driver_names(drivers),
            dagger=config.to_dict(),
        )
    finally:
        env.close()
    return cars, state, attrs


def _record(job, learner: ShippedFile) -> EncodedEpisode:
    collect_config, config, item, k, index = job
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    cars, state, attrs = record_dagger_episode(item, k, collect_config, config, learner.local_path())
    return encode(index, cars, state, attrs)


def dagger_round(
    dataset_dir, config: DaggerConfig, workers: int = 1, progress: bool = True, backend: Backend | None = None
) -> dict:
    """Record one round into `dataset_dir` (resuming); returns statistics of the episodes recorded now.

    `backend` says where the episodes run (default: `workers` local processes); the
    learner checkpoint is sent to the workers once for the round.
    """

    root = Path(dataset_dir)
    if not (root / "dataset.json").exists():
        raise FileNotFoundError(
            f"{root} is not a dataset (no dataset.json): run `rc-testbed collect --out {root}` first"
        )
    if not Path(config.learner).is_file():
        raise FileNotFoundError(f"learner checkpoint {config.learner} not found (train one with `rc-testbed train`)")
    with DatasetLock(root):
        return _record_round(root, config, backend or Backend(workers=workers), progress)


def _record_round(root: Path, config: DaggerConfig, backend: Backend, progress: bool) -> dict:

    meta = init_dataset(root, {})  # reopen: checks the schema version, removes stale temporaries
    stored = dict(meta["config"])
    # Datasets from before the vehicle interface were recorded without one: their rounds drive so too.
    stored.setdefault("interface", "ideal")
    collect_config = from_dict(CollectConfig, stored, where=f"{root}/dataset.json config")
    plan = get_plan(config.plan)
    # A bad --task-kwargs fails here, before the round is written into dataset.json.
    episode_config = round_collect_config(collect_config, config)
    for task in sorted({item.task for item in plan}):
        suite.make_config("track", task, {**episode_config.task_kwargs, **episode_config.interface_kwargs()})
    numbering = dataset_numbering(meta)
    if config.round > max_rounds(numbering) or config.episodes > max_episodes(config.round, numbering):
        raise DatasetError(
            f"{root} numbers its episodes as rc_testbed did before numbering 2: at most {max_rounds(numbering)} "
            f"DAgger rounds of {max_episodes(1, numbering)} episodes; record larger rounds on a dataset "
            "collected with this rc_testbed"
        )
    if not any(is_collected(e, numbering) for e in finished_episodes(root)):
        raise DatasetError(f"{root} has no collected episodes to extend (run or resume `rc-testbed collect`)")
    rounds = {r["round"]: r for r in meta.get("dagger_rounds", [])}
    old = rounds.get(config.round)
    asked = json.loads(json.dumps(config.to_dict()))
    if old is not None and (changed := config_differences({k: old.get(k) for k in asked}, asked)):
        listing = "; ".join(f"{key}: {old.get(key)!r} recorded, {asked[key]!r} asked" for key in changed)
        raise DatasetError(
            f"{root}: DAgger round {config.round} was recorded with other settings ({listing}); "
            f"resume it with those, or record round {max(rounds) + 1}"
        )
    rounds[config.round] = {**config.to_dict(), "learner_epoch": load_checkpoint(config.learner).get("epoch")}
    update_meta(root, "dagger_rounds", [rounds[r] for r in sorted(rounds)])

    order = schedule(plan, config.episodes)
    done = finished_episodes(root)
    indices = [dagger_episode_index(config.round, k, numbering) for k in range(config.episodes)]
    jobs = [(collect_config, config, plan[order[k]], k, index) for k, index in enumerate(indices) if index not in done]
    learner = ShippedFile.read(config.learner) if jobs else None
    stats = run_episode_jobs(root, jobs, backend, _record, f"dagger round {config.round}", progress, learner)
    stats["episodes_skipped"] = config.episodes - len(jobs)
    return stats
