"""Target speed along a lane, as a closed-form pure function of arc length.

The circuit's only curved pieces are four arcs of one radius, so the classic
forward-backward speed-profile pass has a closed form. On a path at lateral
offset d a corner's curvature is 1 / (R - d), so the grip-limited corner speed
is v_c = sqrt(a_lat_max * (R - d)). Around each corner the speed may be at most

  v_c                                         inside the corner,
  sqrt(v_c^2 + 2 * decel * (distance to its entry))  before it (braking),
  sqrt(v_c^2 + 2 * accel * (distance since its exit)) after it (accelerating out),

and the profile is the minimum of these envelopes over all four corners and the
cruise speed. Distances are centre-line arc lengths; they equal the lane's own
arc length on the straights, where braking and accelerating happen.

A layout (world/layout.py) has curvature that varies along the lap, so its
profile is computed on the samples of the lane's path: the grip limit
sqrt(a_lat_max / |k_d|) (k_d = k / (1 - k d), the lane's curvature) capped at the
cruise speed, then every sample's braking and accelerating envelopes, the same
minimum as above. In v^2 those envelopes are straight lines in the lane's own
arc length S, so the minimum over samples is a running minimum:

  v_brake(i)^2  = min over j ahead  of (v_lim(j)^2 + 2 decel S(j)) - 2 decel S(i)
  v_launch(i)^2 = min over j behind of (v_lim(j)^2 - 2 accel S(j)) + 2 accel S(i)

taken over three laps end to end so the seam sees the corners on both sides of it.
It is cached per (layout, lane offset, limits) and interpolated in s.
"""

from __future__ import annotations

import functools
import math
from dataclasses import asdict, dataclass

import numpy as np

from rc_testbed.world.layout import TrackLayout
from rc_testbed.world.track import Track, TrackConfig, corner_entries, gap_ahead


@dataclass(frozen=True)
class SpeedProfileConfig:
    """Limits of the speed profile (SI units)."""

    cruise_speed_mps: float = 6.0  # on the straights
    a_lat_max_mps2: float = 6.5  # corner limit; tyre grip allows ~9 m/s^2, the rest is margin
    decel_mps2: float = 4.0  # braking before corner entries (the motors brake at up to ~5.5)
    accel_mps2: float = 5.0  # accelerating out of corners (about what the motors give)

    def __post_init__(self):
        for name, value in asdict(self).items():
            if not value > 0:
                raise ValueError(f"SpeedProfileConfig.{name} must be > 0, got {value!r}")

    def to_dict(self) -> dict:
        return asdict(self)


def corner_speed(track: TrackConfig, d_m, a_lat_max_mps2: float):
    """Grip-limited speed (m/s) in a corner of the rectangle on the path at lateral offset `d_m`."""
    radius = track.corner_radius_m - np.asarray(d_m, dtype=float)
    return np.sqrt(a_lat_max_mps2 * np.maximum(radius, 1e-6))


def target_speed(track: Track, s_m, d_m, config: SpeedProfileConfig):
    """Target speed (m/s) at arc length `s_m` (m) on the path at offset `d_m` (m); vectorised.

    Two floats on the rectangle give a float, from the same formulas in `math`
    (`_rectangle_speed`: a driver asks once a step, where numpy's per-call cost is
    most of the work); anything else gives an array.
    """
    if isinstance(track, TrackLayout):
        return _layout_target_speed(track, s_m, d_m, config)
    if type(s_m) is float and type(d_m) is float:
        return _rectangle_speed(track, s_m, d_m, config)
    s = np.mod(np.asarray(s_m, dtype=float), track.length_m)
    v_corner = np.broadcast_to(corner_speed(track, d_m, config.a_lat_max_mps2), s.shape)
    corner_length = 0.5 * np.pi * track.corner_radius_m
    v = np.full(s.shape, config.cruise_speed_mps)
    for entry in corner_entries(track):
        exit_ = entry + corner_length
        to_entry = gap_ahead(track, s, entry)
        since_exit = gap_ahead(track, exit_, s)
        inside = to_entry > track.length_m - corner_length  # s lies in [entry, exit)
        brake = np.sqrt(v_corner**2 + 2.0 * config.decel_mps2 * to_entry)
        launch = np.sqrt(v_corner**2 + 2.0 * config.accel_mps2 * since_exit)
        envelope = np.where(inside, v_corner, np.minimum(brake, launch))
        v = np.minimum(v, envelope)
    return v


def _rectangle_speed(track: TrackConfig, s_m: float, d_m: float, config: SpeedProfileConfig) -> float:
    """`target_speed` of one point on the rectangle, operation for operation in floats (equal results:
    tests/test_drivers_pure.py)."""
    length = track.length_m
    s = s_m % length
    v_corner = math.sqrt(config.a_lat_max_mps2 * max(track.corner_radius_m - d_m, 1e-6))
    corner_length = 0.5 * math.pi * track.corner_radius_m
    v = config.cruise_speed_mps
    for entry in _corner_entries(track):
        to_entry = (entry - s) % length
        since_exit = (s - (entry + corner_length)) % length
        if to_entry > length - corner_length:  # s lies in [entry, exit)
            envelope = v_corner
        else:
            brake = math.sqrt(v_corner * v_corner + 2.0 * config.decel_mps2 * to_entry)
            launch = math.sqrt(v_corner * v_corner + 2.0 * config.accel_mps2 * since_exit)
            envelope = min(brake, launch)
        v = min(v, envelope)
    return v


@functools.lru_cache(maxsize=64)
def _corner_entries(track: TrackConfig) -> tuple[float, ...]:
    return tuple(float(entry) for entry in corner_entries(track))


def _layout_target_speed(track: TrackLayout, s_m, d_m, config: SpeedProfileConfig):
    s, d = np.broadcast_arrays(np.mod(np.asarray(s_m, dtype=float), track.length_m), np.asarray(d_m, dtype=float))
    v = np.empty(s.shape)
    for offset in np.unique(d):
        here = d == offset
        v[here] = np.interp(s[here], track.path.s_m, lane_profile(track, float(offset), config))
    return v


@functools.lru_cache(maxsize=64)
def lane_profile(track: TrackLayout, d_m: float, config: SpeedProfileConfig) -> np.ndarray:
    """Target speed (m/s) at each sample of the layout (N + 1, the last repeating the first) on the path at `d_m`."""
    path = track.path
    k = path.curvature_1pm[:-1]
    stretch = 1.0 - k * d_m  # lane arc length per centre-line metre
    k_lane = k / stretch
    v_lim2 = np.minimum(config.cruise_speed_mps**2, config.a_lat_max_mps2 / np.maximum(np.abs(k_lane), 1e-9))
    step = path.spacing_m * 0.5 * (stretch + np.roll(stretch, -1))  # lane length from sample i to i + 1
    n = len(k)
    lane_s = np.concatenate([[0.0], np.cumsum(np.tile(step, 3))])[:-1]  # (3n,) three laps end to end
    lim = np.tile(v_lim2, 3)
    brake = np.minimum.accumulate((lim + 2 * config.decel_mps2 * lane_s)[::-1])[::-1] - 2 * config.decel_mps2 * lane_s
    launch = np.minimum.accumulate(lim - 2 * config.accel_mps2 * lane_s) + 2 * config.accel_mps2 * lane_s
    v = np.sqrt(np.minimum(brake, launch)[n : 2 * n])
    profile = np.append(v, v[0])
    profile.setflags(write=False)
    return profile
