"""The lane-keeping expert: pure pursuit on a lane's centre line plus a speed profile.

Stateless on purpose: its command is a function of the current state only, so
it can label any state a learner visits (DAgger) or a noisy rollout reaches
(DART, recovery injection).
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass

import numpy as np

from rc_testbed.drivers import pure_pursuit as pp
from rc_testbed.drivers.base import DriverOutput, clean_output, clip_unit
from rc_testbed.drivers.speed_profile import SpeedProfileConfig, target_speed
from rc_testbed.world.commands import DriveTrainConfig
from rc_testbed.world.fleet import CarState
from rc_testbed.world.track import Track, lane_center_offset
from rc_testbed.world.track_point import centerline_point, project_point

# A reference path: a constant lateral offset (m) or a function of arc length (m) -> offset (m).
Reference = float | Callable[[float], float]

_DRIVE = DriveTrainConfig()


@dataclass(frozen=True)
class LaneKeeperConfig:
    """Gains and limits of the lane keeper (SI units)."""

    cruise_speed_mps: float = 6.0
    a_lat_max_mps2: float = 6.5
    decel_mps2: float = 4.0
    accel_mps2: float = 5.0
    speed_scale: float = 1.0  # multiplies the whole profile (leaders drive at a fraction)
    # The profile is read this far ahead so the motor's braking lag still meets corner entries.
    speed_preview_s: float = 0.3
    lookahead_base_m: float = 0.4
    lookahead_gain_s: float = 0.25  # lookahead grows 0.25 m per m/s
    lookahead_min_m: float = 0.6
    lookahead_max_m: float = 2.4
    # Steering never asks for more than this lateral acceleration (grip is ~9 m/s^2), so a
    # far-off reference (recovery, swerves) is rejoined without a spin.
    steer_a_lat_max_mps2: float = 8.0
    # Throttle = v_target / top speed (feed-forward) + gain * speed error (feedback).
    top_speed_mps: float = 6.8
    speed_gain_per_mps: float = 0.3
    wheelbase_m: float = _DRIVE.wheelbase_m
    max_steer_rad: float = _DRIVE.max_steer_rad
    rear_axle_offset_m: float = 0.165  # chassis origin to rear axle (rc_car.xml)

    def __post_init__(self):
        if not 0 < self.speed_scale <= 1.5:
            raise ValueError(f"speed_scale must be in (0, 1.5], got {self.speed_scale!r}")
        if not self.lookahead_min_m <= self.lookahead_max_m:
            raise ValueError("lookahead_min_m must be <= lookahead_max_m")
        self.speed_profile()  # validates the profile limits

    def speed_profile(self, cruise_speed_mps: float | None = None) -> SpeedProfileConfig:
        cruise = self.cruise_speed_mps if cruise_speed_mps is None else cruise_speed_mps
        return _profile_config(cruise, self.a_lat_max_mps2, self.decel_mps2, self.accel_mps2)

    def to_dict(self) -> dict:
        return asdict(self)


@functools.lru_cache(maxsize=256)
def _profile_config(cruise: float, a_lat_max: float, decel: float, accel: float) -> SpeedProfileConfig:
    """One frozen config per set of limits: the drivers ask at every step, and building one validates it."""
    return SpeedProfileConfig(cruise, a_lat_max, decel, accel)


def throttle_command(v_target_mps: float, speed_mps: float, top_speed_mps: float, gain_per_mps: float) -> float:
    """Throttle in [-1, 1]: feed-forward v_target / top speed plus a proportional speed-error term."""
    return clip_unit(v_target_mps / top_speed_mps + gain_per_mps * (v_target_mps - speed_mps))


class LaneKeeper:
    """Keeps `lane` at the profile speed; also steers to any reference path for other drivers."""

    mode = "lap"
    sees_others = False  # it keeps its lane whatever the other cars do (drivers/base.py)

    def __init__(self, track: Track, lane: int, config: LaneKeeperConfig = LaneKeeperConfig()):
        self.track = track
        self.lane = lane
        self.config = config
        self.lane_offset_m = lane_center_offset(track, lane)

    def reset(self, rng: np.random.Generator) -> None:
        """Nothing to reset: the lane keeper is stateless."""

    # -- the pieces, reused by the overtake and recovery drivers ---------------------------

    def steering(self, ego: CarState, reference: Reference | None = None) -> float:
        """Pure pursuit steering toward the reference path (default: this lane's centre)."""
        c = self.config
        ref = self.lane_offset_m if reference is None else reference
        ax, ay = pp.rear_axle(ego.x_m, ego.y_m, ego.yaw_rad, c.rear_axle_offset_m)
        s_axle, _ = project_point(self.track, ax, ay)
        lookahead = pp.lookahead_distance(
            ego.speed_mps, c.lookahead_base_m, c.lookahead_gain_s, c.lookahead_min_m, c.lookahead_max_m
        )
        s_goal = s_axle + lookahead
        d_goal = float(ref(s_goal)) if callable(ref) else float(ref)
        gx, gy, _, _ = centerline_point(self.track, s_goal, d_goal)
        lx, ly = pp.to_car_frame(gx, gy, ax, ay, ego.yaw_rad)
        kappa_max = c.steer_a_lat_max_mps2 / max(ego.speed_mps, 1.0) ** 2
        kappa = min(kappa_max, max(-kappa_max, pp.pursuit_curvature(lx, ly)))
        return pp.curvature_to_steering(kappa, c.wheelbase_m, c.max_steer_rad)

    def target_speed(
        self, ego: CarState, profile_offset_m: float | None = None, cruise_speed_mps: float | None = None
    ) -> float:
        """Profile speed (m/s) a preview time ahead, on the path at `profile_offset_m`."""
        c = self.config
        d = self.lane_offset_m if profile_offset_m is None else profile_offset_m
        s_preview = ego.s_m + max(ego.speed_mps, 0.0) * c.speed_preview_s
        v = target_speed(self.track, s_preview, d, c.speed_profile(cruise_speed_mps))
        return float(c.speed_scale * v)

    def throttle(self, ego: CarState, v_target_mps: float) -> float:
        c = self.config
        return throttle_command(v_target_mps, ego.speed_mps, c.top_speed_mps, c.speed_gain_per_mps)

    # -- the driver ------------------------------------------------------------------------

    def command(self, ego: CarState) -> tuple[float, float]:
        """The clean lane-keeping command (steering, throttle) for this state."""
        return self.steering(ego), self.throttle(ego, self.target_speed(ego))

    def act(self, ego: CarState, others: Sequence[CarState] = (), time_s: float = 0.0) -> DriverOutput:
        steering, throttle = self.command(ego)
        return clean_output(steering, throttle, self.mode, "lane_keep")
