"""Track domain: lane keeping and the paper's two overtaking cases.

Actions (per acting car)
  | index | meaning  | range   | unit                                              |
  |-------|----------|---------|---------------------------------------------------|
  | 0     | steering | [-1, 1] | receiver PWM; +1 = full left lock (0.38 rad)      |
  | 1     | throttle | [-1, 1] | receiver PWM; +1 = full speed (24 km/h), <0 brake then reverse |

Observations (per acting car, `OrderedDict`)
  | key            | shape       | unit  | meaning                                                   |
  |----------------|-------------|-------|-----------------------------------------------------------|
  | speed          | (1,)        | m/s   | along the heading, negative when reversing                 |
  | pose           | (3,)        | m, rad| x, y, yaw in the world frame                               |
  | progress       | (1,)        | m     | signed distance driven along the track since the start     |
  | lateral_offset | (1,)        | m     | from the centre line, + to the left (infield); lanes at +-0.45 |
  | heading_error  | (1,)        | rad   | yaw minus the track direction, in (-pi, pi]                |
  | others         | (n-1, 4)    | m, m, m/s, rad | per other car: gap ahead along the track (signed), lateral offset, speed, relative yaw |
  | fisheye        | (160,160,3) | uint8 | 185 degree image, only with `pixels=True`                  |

Reward per step: progress (m) - 0.1 while straddling a line or edge - 10 in
contact - 10 on leaving the track (terms in `task.reward_terms`).

Ends: crashed, off_track (terminal, discount 0), lap_complete / overtake_complete
(success, terminal), time_up (time limit, discount 1).

Commands reach every car (the acting ones and the scripted ones) through the
vehicle interface (`interface`, `latency_s`; world/interface.py): by default the
paper car's camera-to-wheel chain, about 38 ms, a slew-limited servo and a hobby
ESC. `interface="ideal"` without randomisation is the v0 behaviour, bit for bit.
With randomisation, v1 draws two more values (the interface's delay and servo
scales) after the model's, so the cars start elsewhere than in v0.

Version history
  v1 (0.2.0): the vehicle interface, default `paper`; scripted drivers act on the
              cars predicted one mean delay ahead; `actuation_latency_s` replaced by
              `interface` and `latency_s`.
  v0 (0.1.0): first release.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from rc_testbed.drivers.leader import Leader, Stationary
from rc_testbed.suite.base import CommonConfig, RCTask
from rc_testbed.suite.physics import RCPhysics
from rc_testbed.suite.registry import TaskKind
from rc_testbed.world.fleet import CAR_HALF_LENGTH_M, CAR_HALF_WIDTH_M, CarState
from rc_testbed.world.scene import SceneConfig, build_model, pose_on_track, set_car_pose
from rc_testbed.world.track import (
    LANE_INNER,
    LANE_OUTER,
    Track,
    TrackConfig,
    corner_midpoints,
    in_lane,
    lane_center_offset,
    progress_delta,
    straight_midpoints,
)

LANE_NAMES = {"inner": LANE_INNER, "outer": LANE_OUTER}
# The rectangle's place names by kind. On a layout that lacks them they mean the layout's
# first section of that kind, so the scenario files' Case A ("bottom") and Case B
# ("bottom_right") run unchanged on every layout.
RECTANGLE_PLACE_KINDS = {
    **{name: "straight" for name in straight_midpoints(TrackConfig())},
    **{name: "corner" for name in corner_midpoints(TrackConfig())},
}


def location_s(track: Track, location: str) -> float:
    """Arc length (m) of an overtaking place: a straight or corner the track names, "straight" or
    "corner" (the track's first of that kind), or on a layout a rectangle place name (by its kind)."""
    places = {"straight": straight_midpoints(track), "corner": corner_midpoints(track)}
    named = {**places["straight"], **places["corner"]}
    if location in named:
        return named[location]
    kind = location if location in places else RECTANGLE_PLACE_KINDS.get(location)
    if kind is None:
        raise ValueError(f"location must be one of {list(named)} or 'straight'/'corner', got {location!r}")
    if not places[kind]:
        raise ValueError(f"location {location!r} asks for a {kind}, but this track has no {kind} section")
    return next(iter(places[kind].values()))


def lane_index(name_or_index) -> int:
    if isinstance(name_or_index, str):
        if name_or_index not in LANE_NAMES:
            raise ValueError(f"lane must be one of {sorted(LANE_NAMES)}, got {name_or_index!r}")
        return LANE_NAMES[name_or_index]
    return int(name_or_index)


@dataclass(frozen=True)
class LaneKeepConfig:
    """`track/lane_keep`: the ego laps in its lane; optionally a second scripted car half a lap ahead."""

    track: Track = field(default_factory=TrackConfig)  # the rectangle or a layout (world/layout.py)
    n_cars: int = 1  # 2 adds a scripted car half a lap ahead in the other lane
    lane: str = "inner"  # ego's lane
    start_s_m: float | None = None  # None: random start anywhere on the lap
    start_speed_mps: float = 0.0
    laps: int | None = None  # end with lap_complete after this many laps; None: run to the time limit
    other_speed_mps: float = 4.0  # cruise speed of the scripted second car
    common: CommonConfig = field(default_factory=lambda: CommonConfig(time_limit_s=60.0))


@dataclass(frozen=True)
class OvertakeConfig:
    """`track/overtake_straight` (the paper's Case A) and `track/overtake_corner` (Case B).

    A slower car starts ahead of the ego in the ego's lane; the ego must pass it in
    the free lane and return to its own lane without contact.
    """

    track: Track = field(default_factory=TrackConfig)  # the rectangle or a layout (world/layout.py)
    # A straight (bottom, right, top, left) or a corner (bottom_right, ...), a layout's section
    # name, or "straight" / "corner"; see location_s.
    location: str = "bottom"
    lane: str = "outer"  # lane of both cars at the start; the other lane is free
    speed_ratio: float = 0.0  # leader speed / ego reference speed; 0 = stationary
    reference_speed_mps: float = 5.0  # the expert's cruise speed the ratio refers to
    initial_gap_m: float = 8.0  # arc length from the ego's centre to the leader's, at the start
    gap_jitter_m: float = 1.0  # +- uniform jitter of the gap, from the episode's random state
    start_speed_mps: float = 3.0  # the ego starts rolling, as in a lap
    clear_margin_m: float = 1.0  # ego must be this far ahead of the leader's front to be 'past'
    end_on_overtake: bool = True  # end with overtake_complete when past and back in lane
    common: CommonConfig = field(default_factory=lambda: CommonConfig(time_limit_s=25.0))

    def __post_init__(self):
        location_s(self.track, self.location)  # a ValueError naming the valid places
        lane_index(self.lane)
        if not 0.0 <= self.speed_ratio < 1.0:
            raise ValueError(f"speed_ratio must be in [0, 1) (the leader is slower), got {self.speed_ratio}")


class LaneKeep(RCTask):
    """The ego laps in its lane."""

    def __init__(self, config: LaneKeepConfig, random=None):
        super().__init__(config.common, n_cars=config.n_cars, random=random)
        self.config = config
        self.ego_lane = lane_index(config.lane)

    def place_cars(self, physics: RCPhysics) -> None:
        track = physics.track
        s0 = self.config.start_s_m
        if s0 is None:
            s0 = self.random.uniform(0, track.length_m)
        # Small lateral and heading jitter so seeds differ even with a fixed start.
        d0 = lane_center_offset(track, self.ego_lane) + self.random.uniform(-0.05, 0.05)
        x, y, yaw = pose_on_track(track, s0, d0)
        set_car_pose(
            physics.model.ptr,
            physics.data.ptr,
            0,
            x,
            y,
            yaw + self.random.uniform(-0.03, 0.03),
            self.config.start_speed_mps,
        )
        if self.n_cars > 1:
            other_lane = LANE_OUTER if self.ego_lane == LANE_INNER else LANE_INNER
            x, y, yaw = pose_on_track(track, s0 + 0.5 * track.length_m, lane_center_offset(track, other_lane))
            set_car_pose(physics.model.ptr, physics.data.ptr, 1, x, y, yaw, self.config.start_speed_mps)

    def scripted_drivers(self, physics: RCPhysics) -> dict:
        if self.n_cars == 1 or self.common.agents > 1:
            return {}

        other_lane = LANE_OUTER if self.ego_lane == LANE_INNER else LANE_INNER
        return {
            1: Leader(physics.track, other_lane, speed_fraction=1.0, reference_speed_mps=self.config.other_speed_mps)
        }

    def check_outcome(self, physics: RCPhysics, states: list[CarState]) -> str | None:
        laps = self.config.laps
        if laps is not None and self.progress_m[0] >= laps * physics.track.length_m:
            return "lap_complete"
        return None


class Overtake(RCTask):
    """A slower (or stationary) car ahead in the ego's lane, on a straight or in a corner."""

    def __init__(self, config: OvertakeConfig, random=None):
        super().__init__(config.common, n_cars=2, random=random)
        self.config = config
        self.ego_lane = lane_index(config.lane)
        self.passed = False
        self.min_gap_m = np.inf

    def location_s(self, track: Track) -> float:
        return location_s(track, self.config.location)

    def place_cars(self, physics: RCPhysics) -> None:
        track, c = physics.track, self.config
        gap = c.initial_gap_m + self.random.uniform(-1, 1) * c.gap_jitter_m
        leader_speed = c.speed_ratio * c.reference_speed_mps
        # A moving leader travels while the ego closes in: start it earlier so the
        # pass happens around the chosen location.
        closing = max(c.reference_speed_mps - leader_speed, 0.5)
        s_leader = self.location_s(track) - leader_speed * gap / closing
        s_ego = s_leader - gap
        d = lane_center_offset(track, self.ego_lane)
        x, y, yaw = pose_on_track(track, s_ego, d + self.random.uniform(-0.03, 0.03))
        set_car_pose(physics.model.ptr, physics.data.ptr, 0, x, y, yaw, c.start_speed_mps)
        x, y, yaw = pose_on_track(track, s_leader, d)
        set_car_pose(physics.model.ptr, physics.data.ptr, 1, x, y, yaw, leader_speed)
        self.passed = False
        self.min_gap_m = np.inf

    def scripted_drivers(self, physics: RCPhysics) -> dict:
        if self.common.agents > 1:
            return {}

        if self.config.speed_ratio == 0.0:
            return {1: Stationary()}
        return {
            1: Leader(
                physics.track,
                self.ego_lane,
                speed_fraction=self.config.speed_ratio,
                reference_speed_mps=self.config.reference_speed_mps,
            )
        }

    def ego_lead_m(self, physics: RCPhysics, states: list[CarState]) -> float:
        """How far the ego's centre is ahead of the leader's centre along the track (m)."""
        return float(progress_delta(physics.track, states[1].s_m, states[0].s_m))

    def check_outcome(self, physics: RCPhysics, states: list[CarState]) -> str | None:
        lead = self.ego_lead_m(physics, states)
        distance = np.hypot(states[0].x_m - states[1].x_m, states[0].y_m - states[1].y_m)
        self.min_gap_m = min(self.min_gap_m, float(distance))
        self.passed |= lead > 2 * CAR_HALF_LENGTH_M + self.config.clear_margin_m
        back_in_lane = in_lane(physics.track, states[0].lateral_m, self.ego_lane, CAR_HALF_WIDTH_M)
        if self.passed and back_in_lane and self.config.end_on_overtake:
            return "overtake_complete"
        return None


def build_lane_keep_scene(config: LaneKeepConfig):
    return build_model(SceneConfig(track=config.track, n_cars=config.n_cars))


def build_overtake_scene(config: OvertakeConfig):
    return build_model(SceneConfig(track=config.track, n_cars=2))


LANE_KEEP = TaskKind(LaneKeepConfig, LaneKeep, build_lane_keep_scene)
OVERTAKE = TaskKind(OvertakeConfig, Overtake, build_overtake_scene)
