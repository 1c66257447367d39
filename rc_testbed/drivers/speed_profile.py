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
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from rc_testbed.world.track import TrackConfig, corner_entries, gap_ahead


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
    """Grip-limited speed (m/s) in a corner on the path at lateral offset `d_m`."""
    radius = track.corner_radius_m - np.asarray(d_m, dtype=float)
    return np.sqrt(a_lat_max_mps2 * np.maximum(radius, 1e-6))


def target_speed(track: TrackConfig, s_m, d_m, config: SpeedProfileConfig):
    """Target speed (m/s) at arc length `s_m` (m) on the path at offset `d_m` (m); vectorised."""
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
