"""Track domain: a race of two cars; the first to complete `laps` laps wins.

Both cars are agents with `agents=2` (the PettingZoo adapter,
suite/pettingzoo_adapter.py); with `agents=1` car 1 is a scripted rival
(`rival`: a lane keeper, or the overtaking expert) and the race is a
single-agent task like the others.

The grid: car 0 at the start line in `lanes[0]`, car 1 `grid_gap_m` behind it in
`lanes[1]` (0: side by side). Every car finishes at the same line, `laps` laps
past car 0's start, so a car further back has that much further to go. The inner
lane is shorter but its corners are slower (track.py, speed_profile.py); which
seat the lanes favour is what the scripted baseline measures
(`pettingzoo_adapter.seat_baseline`).

Actions and observations per acting car: as the other track tasks
(suite/track_tasks.py), plus
  | key            | shape | unit | meaning                                               |
  |----------------|-------|------|-------------------------------------------------------|
  | distance_to_go | (1,)  | m    | along the track to the finish line; <= 0 once crossed |

Reward per step and car (`task.reward_terms`): progress (m) - `contact_penalty`
(1 by default) per step touching the other car + `win_reward` to the winner and
minus it to the loser on the step the race is decided - `off_track_penalty` (10)
on leaving the track. No lane penalty: racing cars use both lanes.

Each car's race status (`task.car_status`, `RACE_STATUSES`):
  running    still racing
  won        crossed the line first (a dead heat: both won)
  lost       the other car won first
  off_track  left the track: out of the race, its car brakes to a stop where it is
  time_up    (from `agent_statuses()`) still racing when the time limit came
Contact is not an end: racing cars touch, and pay for it. The race goes on while
an acting car is still racing; it ends when the line is crossed (`status`
`lap_complete`: the race is complete, `car_status` says who won) or when every
acting car is out (`off_track`). With `agents=1`, `lap_complete` therefore also
ends a race the rival won: read `car_status[0]` (or the sign of the race term).

Version history
  v1 (0.2.0): first release (the suite's version).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from dm_env import specs

from rc_testbed.drivers.base import Driver, DriverOutput
from rc_testbed.drivers.lane_keeper import LaneKeeper
from rc_testbed.drivers.leader import Stationary
from rc_testbed.drivers.overtake import OvertakeDriver
from rc_testbed.suite import rewards
from rc_testbed.suite.base import CommonConfig, RCTask
from rc_testbed.suite.physics import RCPhysics
from rc_testbed.suite.registry import TaskKind
from rc_testbed.suite.track_tasks import lane_index
from rc_testbed.world.fleet import CAR_HALF_LENGTH_M, CAR_HALF_WIDTH_M, CarState
from rc_testbed.world.scene import SceneConfig, build_model, pose_on_track, set_car_pose
from rc_testbed.world.track import LANES, Track, TrackConfig, in_lane, lane_center_offset, on_track

N_CARS = 2
RACE_STATUSES = ("running", "won", "lost", "off_track", "time_up")
RIVALS = ("lane_keeper", "overtake")
PARKED_COMMAND = np.zeros(2)  # straight, throttle 0: the motor brakes the car to a stop
# Racing cars use both lanes (no lane penalty); contact is paid per step, as it does not end the race.
RACE_REWARD = rewards.RewardConfig(off_lane_penalty=0.0, contact_penalty=1.0)


@dataclass(frozen=True)
class RaceConfig:
    """`track/race`: two cars, first past the line after `laps` laps wins."""

    track: Track = field(default_factory=TrackConfig)
    laps: int = 2
    lanes: tuple[str, str] = ("inner", "outer")  # car 0's and car 1's lane on the grid
    grid_gap_m: float = 0.0  # car 1 starts this far behind car 0 along the track (centre to centre)
    start_s_m: float | None = None  # car 0's start (the start line); None: anywhere on the lap, at random
    start_speed_mps: float = 0.0  # standing start
    win_reward: float = 20.0  # to the winner; the loser gets minus this
    rival: str = "lane_keeper"  # who drives car 1 when agents=1 (RIVALS), in lanes[1]
    common: CommonConfig = field(default_factory=lambda: CommonConfig(time_limit_s=60.0, reward=RACE_REWARD))

    def __post_init__(self):
        object.__setattr__(self, "lanes", tuple(self.lanes))  # a TOML list
        if len(self.lanes) != N_CARS:
            raise ValueError(f"lanes must name {N_CARS} lanes (car 0's, car 1's), got {list(self.lanes)}")
        for lane in self.lanes:
            lane_index(lane)
        if not (isinstance(self.laps, int) and self.laps >= 1):
            raise ValueError(f"laps must be an integer >= 1, got {self.laps!r}")
        if self.grid_gap_m < 0:
            raise ValueError(f"grid_gap_m must be >= 0 (car 1 starts behind car 0), got {self.grid_gap_m}")
        if self.lanes[0] == self.lanes[1] and self.grid_gap_m < 2 * CAR_HALF_LENGTH_M + 0.2:
            raise ValueError(
                f"both cars start in the {self.lanes[0]} lane: grid_gap_m must be at least "
                f"{2 * CAR_HALF_LENGTH_M + 0.2:.2f} m so they do not overlap, got {self.grid_gap_m}"
            )
        if self.rival not in RIVALS:
            raise ValueError(f"rival must be one of {list(RIVALS)}, got {self.rival!r}")
        if self.win_reward < 0:
            raise ValueError(f"win_reward must be >= 0, got {self.win_reward}")


def race_statuses(
    statuses: Sequence[str], distance_to_go_m: Sequence[float], on_track_now: Sequence[bool]
) -> tuple[str, ...]:
    """Every car's race status after a step, from its status before it (pure).

    A racing car whose centre left the track is out, even if it crossed the line on
    the same step. Of the cars that crossed, the one furthest past the line wins (a
    dead heat: all of them); every other car still racing has lost.
    """
    after = ["off_track" if s == "running" and not on else s for s, on in zip(statuses, on_track_now)]
    crossed = [car for car, s in enumerate(after) if s == "running" and distance_to_go_m[car] <= 0]
    if not crossed:
        return tuple(after)
    furthest = min(distance_to_go_m[car] for car in crossed)
    winners = {car for car in crossed if distance_to_go_m[car] == furthest}
    return tuple("won" if car in winners else "lost" if s == "running" else s for car, s in enumerate(after))


def outcome_term(status_before: str, status_now: str, win_reward: float) -> float:
    """+win_reward on the step a car wins, -win_reward on the step it loses, else 0."""
    if status_before != "running":
        return 0.0
    return {"won": win_reward, "lost": -win_reward}.get(status_now, 0.0)


class RetiringDriver:
    """A scripted rival that brakes to a stop once its race is over (out, or finished)."""

    def __init__(self, driver: Driver, task: Race, car: int):
        self.driver, self.task, self.car = driver, task, car

    def reset(self, rng: np.random.Generator) -> None:
        self.driver.reset(rng)

    def act(self, ego: CarState, others: Sequence[CarState], time_s: float) -> DriverOutput:
        if self.task.car_status[self.car] != "running":
            return Stationary().act(ego, others, time_s)
        return self.driver.act(ego, others, time_s)


class Race(RCTask):
    """Two cars race for `laps` laps; see the module docstring for the rules."""

    def __init__(self, config: RaceConfig, random=None):
        super().__init__(config.common, n_cars=N_CARS, random=random)
        self.config = config
        self.lanes = tuple(lane_index(lane) for lane in config.lanes)
        self.ego_lane = self.lanes[0]  # what the track tasks call car 0's lane
        self.behind_m = np.array([0.0, config.grid_gap_m])  # how far behind the start line each car starts
        self.car_status: tuple[str, ...] = ("running",) * N_CARS
        self._status_before: tuple[str, ...] = self.car_status

    def distance_to_go_m(self, track: Track) -> np.ndarray:
        """Per car, what is left to the finish line along the track (m)."""
        return self.config.laps * track.length_m + self.behind_m - self.progress_m

    def agent_statuses(self) -> list[str]:
        """Each acting car's race status (RACE_STATUSES); a car still racing at the time limit: time_up."""
        statuses = self.car_status[: self.common.agents]
        return ["time_up" if s == "running" and self.status == "time_up" else s for s in statuses]

    # ----- hooks ---------------------------------------------------------------------
    def place_cars(self, physics: RCPhysics) -> None:
        track, c = physics.track, self.config
        s0 = c.start_s_m if c.start_s_m is not None else self.random.uniform(0, track.length_m)
        for car, lane in enumerate(self.lanes):
            # Small lateral and heading jitter so seeds differ even on a fixed grid.
            d = lane_center_offset(track, lane) + self.random.uniform(-0.05, 0.05)
            x, y, yaw = pose_on_track(track, s0 - self.behind_m[car], d)
            yaw += self.random.uniform(-0.03, 0.03)
            set_car_pose(physics.model.ptr, physics.data.ptr, car, x, y, yaw, c.start_speed_mps)
        self.car_status = self._status_before = ("running",) * N_CARS

    def scripted_drivers(self, physics: RCPhysics) -> dict:
        if self.common.agents > 1:
            return {}
        lane = self.lanes[1]
        driver: Driver = LaneKeeper(physics.track, lane)
        if self.config.rival == "overtake":
            driver = OvertakeDriver(physics.track, lane)
        return {1: RetiringDriver(driver, self, 1)}

    def before_step(self, action, physics: RCPhysics) -> None:
        if self.common.agents > 1:
            # A car out of the race brakes to a stop where it is, whatever its policy asks.
            action = [act if self.car_status[car] == "running" else PARKED_COMMAND for car, act in enumerate(action)]
        super().before_step(action, physics)

    def after_physics(self, physics: RCPhysics, states: list[CarState], contacts) -> None:
        self._status_before = self.car_status
        on = [bool(on_track(physics.track, s.lateral_m)) for s in states]
        self.car_status = race_statuses(self.car_status, list(self.distance_to_go_m(physics.track)), on)

    def check_failure(self, physics: RCPhysics, states: list[CarState]) -> str | None:
        # Contact ends nothing here (it is paid in the reward); leaving the track ends one car's race.
        acting = self.car_status[: self.common.agents]
        return "off_track" if all(s == "off_track" for s in acting) else None

    def check_outcome(self, physics: RCPhysics, states: list[CarState]) -> str | None:
        acting_done = "running" not in self.car_status[: self.common.agents]
        return "lap_complete" if acting_done and "won" in self.car_status else None

    def zero_reward_terms(self) -> dict[str, float]:
        return {"progress": 0.0, "off_lane": 0.0, "contact": 0.0, "off_track": 0.0, "race": 0.0}

    def domain_reward_terms(
        self, physics: RCPhysics, states: list[CarState], agent: int, delta_m: float, contacts
    ) -> dict[str, float]:
        before, now = self._status_before[agent], self.car_status[agent]
        if before != "running":
            return self.zero_reward_terms()  # parked after its race: nothing more to earn or lose
        lat = states[agent].lateral_m
        in_a_lane = any(in_lane(physics.track, lat, lane, CAR_HALF_WIDTH_M) for lane in LANES)
        in_contact = any(agent in pair for pair in contacts)
        terms = rewards.reward_terms(delta_m, in_a_lane, in_contact, now == "off_track", self.common.reward)
        return {**terms, "race": outcome_term(before, now, self.config.win_reward)}

    def domain_observations(self, physics: RCPhysics, agent: int, states: list[CarState]) -> dict[str, np.ndarray]:
        obs = super().domain_observations(physics, agent, states)
        obs["distance_to_go"] = np.array([self.distance_to_go_m(physics.track)[agent]])
        return obs

    def domain_observation_specs(self, physics: RCPhysics) -> dict[str, specs.Array]:
        spec = super().domain_observation_specs(physics)
        spec["distance_to_go"] = specs.Array((1,), np.float64, name="distance_to_go")
        return spec


def build_race_scene(config: RaceConfig):
    return build_model(SceneConfig(track=config.track, n_cars=N_CARS))


RACE = TaskKind(RaceConfig, Race, build_race_scene)
