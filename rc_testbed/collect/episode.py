"""Record one episode: suite task + scripted experts -> columns for the data writer."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from rc_testbed import suite
from rc_testbed.collect.plan import PlanItem
from rc_testbed.data.episodes import episode_seed
from rc_testbed.data.schema import MODE_CODES
from rc_testbed.drivers.base import Driver, DriverOutput
from rc_testbed.drivers.dart import DART
from rc_testbed.drivers.lane_keeper import LaneKeeper
from rc_testbed.drivers.leader import Leader
from rc_testbed.drivers.overtake import OvertakeDriver
from rc_testbed.drivers.recovery import OscillatingRecovery, RecoveryConfig
from rc_testbed.world.fleet import CarState
from rc_testbed.world.track import corner_midpoints, straight_midpoints
from rc_testbed.world.track_randomization import randomized_track

# Settings CollectConfig gained after datasets were collected, with what their absence means.
LATER_SETTINGS: dict[str, Any] = {"track_randomization": False}


@dataclass(frozen=True)
class CollectConfig:
    """How a dataset is recorded; saved in dataset.json."""

    plan: str = "paper"
    episodes: int = 24
    episode_seconds: float = 30.0  # sim time per episode (25 Hz frames)
    seed: int = 0  # base seed; episode seeds are seed * 10000 + index
    image_size: int = 160  # fisheye side (px), the paper's 160 x 160
    render_quality: str = "fast"
    # Domain randomisation (suite.randomization): true for every group, a group name or a
    # list of groups, false for none. On by default: the real car never sees one appearance.
    randomization: bool | str | tuple = True
    interface: str = "paper"  # the cars' vehicle interface (world/interface.py), the expert's too
    latency_ms: float | None = None  # None: the profile's own mean camera-to-wheel delay
    task_kwargs: dict = field(default_factory=dict)  # further suite keywords for every episode, applied last
    # DART-style noise (std of the executed steering; throttle gets half) on the ego's every
    # demonstration except the recovery sessions, which perturb already: the paper's human
    # demonstrations were never noise-free. 0: the expert's clean commands.
    demo_noise_std: float = 0.0
    slower_speed_ratio: tuple[float, float] = (0.5, 0.8)  # moving leader: fraction of the ego's speed
    reference_speed_mps: float = 5.0  # ego cruise speed the ratio refers to
    recovery_drive_time_s: tuple[float, float] = (0.3, 1.0)  # lane keeping between swerves (~24 % gated)
    # A new track per episode (world/track_randomization.py): the rectangle's straights, corner
    # radius and lane width, or a layout's scale and lane width (task_kwargs' `track` is the base).
    track_randomization: bool = False

    def __post_init__(self):
        if isinstance(self.randomization, list):  # from JSON
            object.__setattr__(self, "randomization", tuple(self.randomization))
        if not 0 <= self.demo_noise_std <= 1:
            raise ValueError(f"demo_noise_std must be in [0, 1], got {self.demo_noise_std}")

    def to_dict(self) -> dict:
        # A setting added after datasets were made is stored only when it differs from what its
        # absence means, so those datasets (whose dataset.json lacks it) still resume and grow.
        return {k: v for k, v in asdict(self).items() if not (k in LATER_SETTINGS and v == LATER_SETTINGS[k])}

    def interface_kwargs(self) -> dict:
        kwargs: dict[str, Any] = {"interface": self.interface}
        if self.latency_ms is not None:
            kwargs["latency_s"] = self.latency_ms / 1000.0
        return kwargs


def scenario(item: PlanItem, config: CollectConfig, rng: np.random.Generator) -> tuple[dict, dict]:
    """(task_kwargs, driver_spec) of one episode, drawn from its rng."""
    lane = str(rng.choice(["inner", "outer"]))
    kwargs = {
        "pixels": True,
        "image_size": config.image_size,
        "render_quality": config.render_quality,
        "time_limit_s": config.episode_seconds,
        "randomization": list(config.randomization)
        if isinstance(config.randomization, tuple)
        else config.randomization,
        "lane": lane,
        **config.interface_kwargs(),
    }
    spec: dict[str, Any] = {"lane": lane}
    # The task's track, or the one task_kwargs names: where the overtaking places are.
    track = suite.make_config("track", item.task, {k: v for k, v in config.task_kwargs.items() if k == "track"}).track
    if item.kind == "overtake":
        places = corner_midpoints(track) if "corner" in item.task else straight_midpoints(track)
        kwargs.update(location=str(rng.choice(sorted(places))), end_on_overtake=False)
        if item.other == "slower":
            ratio = float(rng.uniform(*config.slower_speed_ratio))
            kwargs.update(speed_ratio=ratio, reference_speed_mps=config.reference_speed_mps, agents=2)
            spec["leader_ratio"] = ratio
        else:
            kwargs.update(speed_ratio=0.0)
    else:
        kwargs.update(n_cars=1, start_speed_mps=3.0)
    kwargs = {**kwargs, **config.task_kwargs}
    if config.track_randomization:  # drawn last: without it, every other draw is as before
        kwargs["track"] = randomized_track(track, rng).to_dict()
    return kwargs, spec


def make_drivers(item: PlanItem, spec: dict, env, config: CollectConfig, clean: bool = False) -> list:
    """One expert per recorded (acting) car.

    clean: the ego's expert without oscillation or noise (a lane keeper for recovery
    and DART sessions), as DAgger's labeller.
    """
    drivers = _experts(item, spec, env, config, clean)
    if config.demo_noise_std > 0 and not clean and item.kind not in ("recovery", "dart"):
        drivers[0] = DART(drivers[0], config.demo_noise_std, 0.5 * config.demo_noise_std, keep_mode=True)
    return drivers


def _experts(item: PlanItem, spec: dict, env, config: CollectConfig, clean: bool) -> list:
    track = env.physics.track
    lane = env.task.ego_lane
    if clean and item.kind in ("recovery", "dart", "laps"):
        return [LaneKeeper(track, lane)]
    if item.kind == "overtake":
        drivers: list[Driver] = [OvertakeDriver(track, lane)]
        if "leader_ratio" in spec:
            drivers.append(Leader(track, lane, spec["leader_ratio"], config.reference_speed_mps))
        return drivers
    if item.kind == "recovery":
        recovery = RecoveryConfig(drive_time_s=config.recovery_drive_time_s)
        return [OscillatingRecovery(LaneKeeper(track, lane), recovery)]
    if item.kind == "dart":
        return [DART(LaneKeeper(track, lane))]
    if item.kind == "laps":
        return [LaneKeeper(track, lane)]
    raise ValueError(f"unknown plan item kind {item.kind!r}")


def record_episode(item: PlanItem, index: int, config: CollectConfig):
    """Drive one episode with the experts; returns (cars, state, attrs) for `write_episode`."""
    seed = episode_seed(config.seed, index)
    rng = np.random.default_rng(seed)
    kwargs, spec = scenario(item, config, rng)
    env = suite.load("track", item.task, task_kwargs={"random": seed, **kwargs})
    try:
        drivers = make_drivers(item, spec, env, config)
        for driver in drivers:
            driver.reset(np.random.default_rng(rng.integers(2**31)))
        cars, state = drive_episode(env, drivers)
        attrs = episode_attrs(env, seed, item.to_dict(), config, kwargs, spec, drivers=driver_names(drivers))
    finally:
        env.close()
    return cars, state, attrs


def driver_names(drivers) -> list[str]:
    """What drove each recorded car, as the episode's `drivers` attribute says it (a class name, wrappers outside)."""
    return [driver_name(d) for d in drivers]


def driver_name(driver) -> str:
    name = getattr(driver, "name", None)
    if isinstance(name, str):
        return name
    # A wrapper (DART noise, oscillation, DAgger's mix) names the expert inside it.
    inner = getattr(driver, "expert", None)
    return f"{type(driver).__name__}({driver_name(inner)})" if inner is not None else type(driver).__name__


def episode_attrs(
    env,
    seed: int,
    item: dict,
    config: CollectConfig,
    kwargs: dict,
    spec: dict,
    *,
    drivers: list[str],
    driver: str | None = None,
    **extra,
) -> dict:
    """The attributes an episode file carries: how it was made, who drove and how it ended.

    drivers: one name per recorded car (`driver_names`); `driver`: who held the record
    button, car 0's driver unless given (`human` for a person at the wheel, whichever car).
    """
    return {
        "seed": seed,
        "plan_item": item["name"],
        "driver": drivers[0] if driver is None else driver,
        "drivers": list(drivers),
        "config": {
            "collect": config.to_dict(),
            "item": item,
            **extra,
            "task_kwargs": kwargs,
            "scenario": spec,
            # What rebuilds the scene, to re-render frames from the stored qpos.
            "scene": {"n_cars": env.physics.n_cars, "track": env.physics.track.to_dict()},
        },
        "fisheye": env.task.lens_intrinsics or {},
        # The camera-to-wheel chain and the perturbations this episode was recorded under.
        "interface": env.task.interface_profile.to_dict(),
        "randomization": env.task.randomization_draws,
        "end_status": env.task.status,
    }


def drive_episode(env, drivers) -> tuple[list[dict], dict]:
    n = len(drivers)
    # Per car, per frame: (fisheye image, expert output, car state, progress (m), time (s)).
    rows: list[list[tuple[np.ndarray, DriverOutput, CarState, float, float]]] = [[] for _ in range(n)]
    qpos, qvel, times = [], [], []
    timestep = env.reset()
    while True:
        observations = timestep.observation if n > 1 else [timestep.observation]
        states = env.physics.car_states()
        # The experts act on the cars as they will be when the command lands (delay compensation);
        # the columns record the state of the frame.
        seen = env.task.driver_states(env.physics, states)
        t = float(env.physics.data.time)
        actions = []
        for car, driver in enumerate(drivers):
            if hasattr(driver, "observe"):  # a learner driving from its camera (DAgger)
                driver.observe(observations[car]["fisheye"])
            out = driver.act(seen[car], [s for s in seen if s.index != car], t)
            actions.append([out.steering, out.throttle])
            rows[car].append((observations[car]["fisheye"], out, states[car], float(env.task.progress_m[car]), t))
        qpos.append(env.physics.data.qpos.copy())
        qvel.append(env.physics.data.qvel.copy())
        times.append(t)
        if timestep.last():
            break
        timestep = env.step(actions if n > 1 else actions[0])
    cars = [_columns(car_rows) for car_rows in rows]
    state = {"qpos": np.array(qpos), "qvel": np.array(qvel), "time_s": np.array(times)}
    return cars, state


def _columns(rows) -> dict[str, np.ndarray]:
    images, outs, states, progress, times = zip(*rows)
    return {
        "images": np.stack(images).astype(np.uint8),
        "steering": np.array([o.label_steering for o in outs], np.float32),
        "throttle": np.array([o.label_throttle for o in outs], np.float32),
        "executed_steering": np.array([o.steering for o in outs], np.float32),
        "executed_throttle": np.array([o.throttle for o in outs], np.float32),
        "gate": np.array([o.gate for o in outs], bool),
        "mode": np.array([MODE_CODES[o.mode] for o in outs], np.uint8),
        "segment": np.zeros(len(rows), np.int32),
        "time_s": np.array(times, np.float64),
        "speed_mps": np.array([s.speed_mps for s in states], np.float32),
        "pose": np.array([[s.x_m, s.y_m, s.yaw_rad] for s in states], np.float32),
        "track": np.array([[p, s.lateral_m, s.heading_error_rad] for s, p in zip(states, progress)], np.float32),
    }
