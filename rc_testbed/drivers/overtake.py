"""The overtaking expert: follow, change to the free lane, pass at full speed, merge back.

Phases (mode in brackets):
  cruise      (lap)       no car ahead in my lane within `detect_range_m`: lane keeping.
  approach    (overtake)  a car ahead in my lane and the free lane is clear: slow to the
                          approach speed, start the lane change once the bumper gap
                          falls below trigger = change length + `trigger_margin_m`.
  follow      (follow)    a car ahead in my lane that I may not pass (passing disabled, or
                          the free lane occupied): adaptive cruise keeps a safe gap.
  change_lane (overtake)  cosine lane change to the free lane, at the approach speed.
  pass        (overtake)  in the free lane at the pass speed (24 km/h in the paper) until
                          my rear bumper clears the passed car's front by the merge margin.
  merge_back  (overtake)  cosine lane change back to my lane; then cruise again.

Gaps are bumper to bumper along the centre line (m). In every phase the speed is
capped so that braking at `decel_mps2` would stop short of a car overlapping my
path, assuming that car keeps its speed. Gate is always True.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass, field

import numpy as np

from rc_testbed.drivers.base import DriverOutput, clean_output
from rc_testbed.drivers.lane_keeper import LaneKeeper, LaneKeeperConfig, Reference
from rc_testbed.drivers.reference import LaneChange, change_length_m
from rc_testbed.world.fleet import CAR_HALF_LENGTH_M, CAR_HALF_WIDTH_M, CarState
from rc_testbed.world.track import LANE_INNER, LANE_OUTER, Track, gap_ahead, lane_center_offset

PHASE_MODES = {
    "cruise": "lap",
    "approach": "overtake",
    "follow": "follow",
    "change_lane": "overtake",
    "pass": "overtake",
    "merge_back": "overtake",
}


@dataclass(frozen=True)
class OvertakeConfig:
    """Thresholds of the overtaking manoeuvre (SI units)."""

    lane_keeper: LaneKeeperConfig = field(default_factory=LaneKeeperConfig)
    pass_speed_mps: float = 6.67  # 24 km/h, the paper's top speed while overtaking
    detect_range_m: float = 15.0  # a car further ahead than this is ignored
    # Approach and lane change at a moderate speed so the change starts close to the
    # other car: in the 185 degree, 160 px fisheye a car 9 m ahead spans under 2 px,
    # 4.5 m ahead about 3 px. A camera policy can only learn a cue it can see.
    approach_speed_mps: float = 4.0
    approach_closing_mps: float = 1.5  # ...but at least this much faster than a moving car ahead
    change_duration_s: float = 0.9  # lane change length = speed * this (cosine: peak 5.5 m/s^2 lateral)
    min_change_length_m: float = 3.0
    trigger_margin_m: float = 1.0  # the lane change ends about this far behind the other car
    merge_margin_m: float = 1.2  # bumper gap ahead of the passed car before merging back
    merge_headway_s: float = 0.3  # plus this times the passed car's speed
    follow_gap_m: float = 1.0  # adaptive cruise: desired gap = this + headway * other speed
    follow_headway_s: float = 0.5
    follow_gain_1ps: float = 0.8  # speed correction per metre of gap error
    min_gap_m: float = 0.4  # the braking envelope stops this far behind
    rear_clear_m: float = 2.0  # the free lane must be empty this far behind me
    allow_pass: bool = True

    def to_dict(self) -> dict:
        return asdict(self)


def bumper_gap_m(track: Track, rear: CarState, front: CarState) -> float:
    """Bumper-to-bumper gap (m) along the centre line from `rear` forward to `front`."""
    return float(gap_ahead(track, rear.s_m, front.s_m)) - 2.0 * CAR_HALF_LENGTH_M


def overlaps_lane(track: Track, car: CarState, lane_offset_m: float) -> bool:
    """Whether any part of `car` lies in the lane centred at `lane_offset_m`."""
    return abs(car.lateral_m - lane_offset_m) < 0.5 * track.lane_width_m + CAR_HALF_WIDTH_M


def stopping_speed_mps(gap_m: float, other_speed_mps: float, decel_mps2: float, min_gap_m: float) -> float:
    """Highest speed from which braking at `decel_mps2` ends `min_gap_m` behind a car keeping its speed."""
    return float(np.sqrt(max(other_speed_mps, 0.0) ** 2 + 2.0 * decel_mps2 * max(gap_m - min_gap_m, 0.0)))


class OvertakeDriver:
    """Overtakes cars blocking `lane` through the other lane, then returns to `lane`."""

    def __init__(self, track: Track, lane: int, config: OvertakeConfig = OvertakeConfig()):
        self.track = track
        self.lane = lane
        self.free_lane = LANE_OUTER if lane == LANE_INNER else LANE_INNER
        self.config = config
        self.keeper = LaneKeeper(track, lane, config.lane_keeper)
        self.own_m = lane_center_offset(track, lane)
        self.free_m = lane_center_offset(track, self.free_lane)
        self.reset(np.random.default_rng(0))

    @property
    def mode(self) -> str:
        return PHASE_MODES[self.phase]

    def reset(self, rng: np.random.Generator) -> None:
        self.phase = "cruise"
        self._change: LaneChange | None = None
        self._passing: int | None = None  # index of the car being passed
        self._blocker: tuple[CarState | None, float] = (None, np.inf)  # car ahead in my lane, its gap

    # -- perception on track coordinates ---------------------------------------------------

    def _ahead(self, ego: CarState, others: Sequence[CarState], lane_offset_m: float):
        """Nearest car ahead within range overlapping the lane at `lane_offset_m`, and its gap."""
        best, best_gap = None, np.inf
        for other in others:
            gap = bumper_gap_m(self.track, ego, other)
            if gap < self.config.detect_range_m and gap < best_gap and overlaps_lane(self.track, other, lane_offset_m):
                best, best_gap = other, gap
        return best, best_gap

    def _lane_clear(
        self, ego: CarState, others: Sequence[CarState], lane_offset_m: float, exclude: int | None = None
    ) -> bool:
        """No car overlaps that lane from `rear_clear_m` behind me to `detect_range_m` ahead."""
        for other in others:
            if other.index == exclude or not overlaps_lane(self.track, other, lane_offset_m):
                continue
            ahead = bumper_gap_m(self.track, ego, other)
            behind = bumper_gap_m(self.track, other, ego)
            if ahead < self.config.detect_range_m or behind < self.config.rear_clear_m:
                return False
        return True

    def _envelope(self, ego: CarState, others: Sequence[CarState]) -> float:
        """Speed cap (m/s) from every car ahead overlapping my own lateral position."""
        c, cap = self.config, np.inf
        for other in others:
            if abs(other.lateral_m - ego.lateral_m) >= 2.0 * CAR_HALF_WIDTH_M + 0.1:
                continue
            gap = bumper_gap_m(self.track, ego, other)
            if gap < c.detect_range_m:
                cap = min(cap, stopping_speed_mps(gap, other.speed_mps, c.lane_keeper.decel_mps2, c.min_gap_m))
        return cap

    # -- the phase machine -----------------------------------------------------------------

    def _start_change(self, ego: CarState, from_m: float, to_m: float) -> None:
        length = change_length_m(
            max(ego.speed_mps, 1.0), self.config.change_duration_s, self.config.min_change_length_m
        )
        self._change = LaneChange(ego.s_m, length, from_m, to_m)

    def _passed_car(self, others: Sequence[CarState]) -> CarState | None:
        """The car being passed, if it is still in `others`."""
        return next((o for o in others if o.index == self._passing), None)

    def _approach_speed(self, blocker: CarState | None) -> float:
        other = 0.0 if blocker is None else max(blocker.speed_mps, 0.0)
        return max(self.config.approach_speed_mps, other + self.config.approach_closing_mps)

    def _update_phase(self, ego: CarState, others: Sequence[CarState]) -> None:
        c = self.config
        if self.phase in ("cruise", "approach", "follow"):
            blocker, gap = self._blocker = self._ahead(ego, others, self.own_m)
            if blocker is None:
                self.phase = "cruise"
                return
            if not (c.allow_pass and self._lane_clear(ego, others, self.free_m)):
                self.phase = "follow"
                return
            trigger = change_length_m(max(ego.speed_mps, 1.0), c.change_duration_s, c.min_change_length_m)
            if gap > trigger + c.trigger_margin_m:
                self.phase = "approach"
                return
            self.phase, self._passing = "change_lane", blocker.index
            self._start_change(ego, self.own_m, self.free_m)
        elif self.phase == "change_lane":
            assert self._change is not None  # set by _start_change on entering the phase
            if self._change.progress(self.track, ego.s_m) >= 1.0:
                self.phase = "pass"
        elif self.phase == "pass":
            passed = self._passed_car(others)
            if passed is not None:
                lead = bumper_gap_m(self.track, passed, ego)
                margin = c.merge_margin_m + c.merge_headway_s * max(passed.speed_mps, 0.0)
                if not margin <= lead < 0.5 * self.track.length_m:
                    return
            if self._lane_clear(ego, others, self.own_m, exclude=self._passing):
                self.phase = "merge_back"
                self._start_change(ego, self.free_m, self.own_m)
        elif self.phase == "merge_back":
            assert self._change is not None  # set by _start_change on entering the phase
            if self._change.progress(self.track, ego.s_m) >= 1.0:
                self.phase, self._change, self._passing = "cruise", None, None

    def act(self, ego: CarState, others: Sequence[CarState] = (), time_s: float = 0.0) -> DriverOutput:
        self._update_phase(ego, others)
        c, keeper = self.config, self.keeper
        reference: Reference
        if self.phase in ("cruise", "approach", "follow"):
            reference, v = self.own_m, keeper.target_speed(ego)
            blocker, gap = self._blocker  # found by _update_phase for this same state
            if self.phase == "approach":
                v = min(v, self._approach_speed(blocker))
            if self.phase == "follow":
                assert blocker is not None  # follow means _update_phase found a car ahead
                desired = c.follow_gap_m + c.follow_headway_s * max(blocker.speed_mps, 0.0)
                v = min(v, max(blocker.speed_mps + c.follow_gain_1ps * (gap - desired), 0.0))
        else:
            # During a change both ends' profiles hold: which is the tighter path depends on the corner's
            # direction (on the rectangle every corner turns left, the larger offset; a layout's concave
            # corners turn right).
            ends: tuple[float, ...]
            if self.phase == "pass":
                reference = self.free_m
                ends = (self.free_m,)
            else:
                change = self._change
                assert change is not None  # set by _start_change on entering change_lane or merge_back
                reference = lambda s: float(change.offset(self.track, s))  # noqa: E731
                ends = (change.from_m, change.to_m)
            v = min(keeper.target_speed(ego, d, cruise_speed_mps=c.pass_speed_mps) for d in ends)
            if self.phase == "change_lane":  # always from my lane to the free one
                v = min(v, self._approach_speed(self._passed_car(others)))
        v = min(v, self._envelope(ego, others))
        return clean_output(keeper.steering(ego, reference), keeper.throttle(ego, v), self.mode, self.phase)
