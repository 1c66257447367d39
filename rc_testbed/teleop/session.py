"""A person drives one car of a track task: the simulator side of `rc-testbed teleop`.

`TeleopSession` owns the environment and the recorder. Each `step(controls)` records
the frame the person saw with the command they sent (as a scripted collection records
its expert) and advances the physics one control tick; a crash or leaving the track
starts the cars again in a new segment. `episode()` gives the columns and attributes
the data writer takes, so a human episode is stored exactly as a scripted one is.

With `car=0` the other car (if the task has one) drives as the task says (parked, or a
slower leader); with `car=1` the person drives that car and car 0 is the scripted
expert (overtaking on the overtaking tasks, lane keeping otherwise): both are recorded.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import mujoco
import numpy as np

from rc_testbed import suite
from rc_testbed.collect.episode import CollectConfig, driver_name, episode_attrs
from rc_testbed.data.episodes import human_episode_seed
from rc_testbed.drivers.lane_keeper import LaneKeeper
from rc_testbed.drivers.overtake import OvertakeDriver
from rc_testbed.errors import ConfigError
from rc_testbed.teleop.controls import ControlConfig, ControlState
from rc_testbed.teleop.recorder import CarFrame, EpisodeRecorder
from rc_testbed.world.track import progress_delta

HUMAN = "human"
PASS_NEAR_M = 3.0  # a change of order closer than this along the track is a pass, not the lap wrapping


@dataclass(frozen=True)
class TeleopConfig:
    """One session at the wheel; saved in every episode it records (config_json under "teleop")."""

    task: str = "lane_keep"
    car: int = 0  # the car the person drives; 1 makes car 0 the scripted expert
    seconds: float = 120.0  # simulated driving time of the session (one episode), resets included
    controls: ControlConfig = field(default_factory=ControlConfig)
    task_kwargs: dict = field(default_factory=dict)  # further suite keywords, applied last

    def __post_init__(self):
        if self.car not in (0, 1):
            raise ValueError(f"car must be 0 or 1, got {self.car!r}")
        if not self.seconds > 0:
            raise ValueError(f"seconds must be > 0, got {self.seconds!r}")

    def to_dict(self) -> dict:
        return asdict(self)


def session_kwargs(config: TeleopConfig, collect: CollectConfig, seed: int) -> dict[str, Any]:
    """The task keywords of a session: the dataset's camera, interface and randomisation, the person's car acting."""
    base = suite.make_config("track", config.task)
    kwargs: dict[str, Any] = {
        "random": seed,
        "pixels": True,
        "image_size": collect.image_size,
        "render_quality": collect.render_quality,
        "randomization": list(collect.randomization)
        if isinstance(collect.randomization, tuple)
        else collect.randomization,
        # One segment may last the whole session; the session itself ends at `seconds`.
        "time_limit_s": config.seconds + 1.0,
        **collect.interface_kwargs(),
    }
    if hasattr(base, "end_on_overtake"):
        kwargs["end_on_overtake"] = False  # a pass is counted, the person drives on
    if config.car == 1:
        if getattr(base, "n_cars", 2) < 2:
            raise ConfigError(f"task {config.task!r} has one car: drive car 0 (--car 0), or a two-car task")
        kwargs["agents"] = 2
    return {**kwargs, **collect.task_kwargs, **config.task_kwargs}


@dataclass(frozen=True)
class View:
    """What the window shows after a tick."""

    fisheye: np.ndarray  # the person's camera (uint8 H x W x 3)
    speed_mps: float
    lateral_m: float
    time_s: float  # simulated driving time of the session
    recording: bool
    recorded_s: float  # the person's recorded (gated) time so far
    overtakes: int
    message: str  # the latest event ("crashed: new start", "erased 2.1 s"), or ""


class TeleopSession:
    """The simulator, the other car's driver and the recorder of one session."""

    def __init__(self, config: TeleopConfig, collect: CollectConfig, k: int):
        self.config = config
        self.collect = collect
        self.seed = human_episode_seed(k)
        self.kwargs = session_kwargs(config, collect, self.seed)
        self.env = suite.load("track", config.task, task_kwargs=self.kwargs)
        self.n_recorded = self.env.task.common.agents
        self.human = config.car
        self._rng = np.random.default_rng(self.seed)
        self.experts = {c: self._expert(c) for c in range(self.n_recorded) if c != self.human}
        self.recorder = EpisodeRecorder(self.n_recorded)
        self.ticks = 0  # control steps driven, resets included
        self.overtakes = 0
        self.statuses: list[str] = []  # how each segment ended
        self.message = ""
        self._chase: mujoco.Renderer | None = None
        self._timestep = self._start()

    # ----- the other car ---------------------------------------------------------
    def _expert(self, car: int):
        track, lane = self.env.physics.track, self.env.task.ego_lane
        overtaking = hasattr(self.env.task.config, "end_on_overtake")
        return OvertakeDriver(track, lane) if overtaking else LaneKeeper(track, lane)

    def _start(self):
        timestep = self.env.reset()
        for expert in self.experts.values():
            expert.reset(np.random.default_rng(self._rng.integers(2**31)))
        self._gap = self._gap_to_other()
        return timestep

    # ----- one tick --------------------------------------------------------------
    @property
    def driven_s(self) -> float:
        return self.ticks * self.env.control_timestep()

    @property
    def done(self) -> bool:
        # Counted in ticks: summing 0.04 s steps in floating point would end a tick early or late.
        return self.ticks >= round(self.config.seconds / self.env.control_timestep())

    def observations(self) -> list[dict]:
        obs = self._timestep.observation
        return list(obs) if self.n_recorded > 1 else [obs]

    def step(self, controls: ControlState) -> None:
        """Record this frame with the person's command and advance one tick (the caller skips paused ticks)."""
        physics, task = self.env.physics, self.env.task
        observations = self.observations()
        states = physics.car_states()
        seen = task.driver_states(physics, states)
        t = float(physics.data.time)
        frames, actions = [], []
        for car in range(self.n_recorded):
            if car == self.human:
                executed = label = controls.command
                gate, mode = controls.gate, self._human_mode(controls.gate)
            else:
                out = self.experts[car].act(seen[car], [s for s in seen if s.index != car], t)
                executed, label, gate, mode = out.command, out.label, out.gate, out.mode
            s = states[car]
            frames.append(
                CarFrame(
                    image=observations[car]["fisheye"],
                    executed=executed,
                    label=label,
                    gate=bool(gate),
                    mode=mode,
                    speed_mps=s.speed_mps,
                    pose=(s.x_m, s.y_m, s.yaw_rad),
                    track=(float(task.progress_m[car]), s.lateral_m, s.heading_error_rad),
                )
            )
            actions.append(list(executed))
        self.recorder.add(frames, t, physics.data.qpos, physics.data.qvel)
        self._timestep = self.env.step(actions if self.n_recorded > 1 else actions[0])
        self.ticks += 1
        gap = self._gap_to_other()
        if self._gap is not None and gap is not None and self._gap > 0 >= gap and self._gap < PASS_NEAR_M:
            self.overtakes += 1  # the other car was just ahead and now is not
        self._gap = gap
        if self._timestep.last() and not self.done:
            self.statuses.append(task.status)
            self.restart(f"{task.status.replace('_', ' ')}: new start")

    def restart(self, message: str = "reset: new start") -> None:
        """Start the cars again; the frames so far stay, the next ones are a new segment."""
        self.recorder.new_segment()
        self._timestep = self._start()
        self.message = message

    def erase(self) -> float:
        """Un-record the person's last `erase_seconds`; returns the recorded seconds removed."""
        frames = int(round(self.config.controls.erase_seconds / self.env.control_timestep()))
        removed = self.recorder.erase(self.human, frames) * self.env.control_timestep()
        self.message = f"erased {removed:.1f} s of recording"
        return removed

    def _human_mode(self, gate: bool) -> str:
        # The paper's record button on lane keeping records return-to-lane corrections.
        if hasattr(self.env.task.config, "end_on_overtake"):
            return "overtake"
        return "recovery" if gate else "lap"

    def _gap_to_other(self) -> float | None:
        """How far the nearest other car is ahead of the person's along the track (m), None alone."""
        states = self.env.physics.car_states()
        if len(states) < 2:
            return None
        me = states[self.human]
        gaps = [float(progress_delta(self.env.physics.track, me.s_m, s.s_m)) for s in states if s.index != me.index]
        return min(gaps, key=abs)

    # ----- what the window shows -------------------------------------------------
    def view(self, controls: ControlState) -> View:
        me = self.env.physics.car_states()[self.human]
        dt = self.env.control_timestep()
        return View(
            fisheye=self.observations()[self.human]["fisheye"],
            speed_mps=float(me.speed_mps),
            lateral_m=float(me.lateral_m),
            time_s=self.driven_s,
            recording=controls.gate,
            recorded_s=self.recorder.gated_frames(self.human) * dt,
            overtakes=self.overtakes,
            message=self.message,
        )

    def chase_image(self, height: int, width: int) -> np.ndarray:
        """The person's car from behind (uint8 height x width x 3)."""
        if self._chase is None or (self._chase.height, self._chase.width) != (height, width):
            if self._chase is not None:
                self._chase.close()
            self._chase = mujoco.Renderer(self.env.physics.model.ptr, height, width)
        camera = self.env.physics.fleet.handles[self.human].chase_camera
        self._chase.update_scene(self.env.physics.data.ptr, camera)
        image: np.ndarray = self._chase.render()
        return image

    # ----- the episode -----------------------------------------------------------
    def episode(self, k: int) -> tuple[list[dict], dict, dict]:
        """(cars, state, attrs) for the data writer: the whole session as one episode."""
        cars, state = self.recorder.columns()
        names = [HUMAN if c == self.human else driver_name(self.experts[c]) for c in range(self.n_recorded)]
        item = {"name": f"teleop_{self.config.task}", "kind": "teleop", "task": self.config.task}
        attrs = episode_attrs(
            self.env,
            self.seed,
            item,
            self.collect,
            self.kwargs,
            {},
            drivers=names,
            driver=HUMAN,
            teleop={**self.config.to_dict(), "k": k},
        )
        # The session's end: its time ran out, or the person quit; each earlier segment's end is listed.
        attrs.update(
            end_status="time_up" if self.done else "quit", segment_end_statuses=self.statuses, overtakes=self.overtakes
        )
        return cars, state, attrs

    def close(self) -> None:
        if self._chase is not None:
            self._chase.close()
            self._chase = None
        self.env.close()
