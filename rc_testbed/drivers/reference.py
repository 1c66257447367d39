"""Reference lateral paths in track coordinates, as pure functions of arc length.

A path is d(s): the lateral offset (m) the driver aims for at arc length s (m).
Lane keeping uses a constant; lane changes and swerves use a cosine blend,
whose lateral acceleration at speed v over a change of size D and length l
peaks at (D / 2) (pi v / l)^2, so a length proportional to speed keeps it
bounded: l = v * duration gives D pi^2 / (2 duration^2).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rc_testbed.world.track import Track, progress_delta


def cosine_blend(u):
    """0 -> 1 smoothly for u in [0, 1] (clipped outside), zero slope at both ends."""
    u = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
    return 0.5 * (1.0 - np.cos(np.pi * u))


@dataclass(frozen=True)
class LaneChange:
    """A cosine lane change from offset `from_m` to `to_m` over `length_m`, starting at `start_s_m`."""

    start_s_m: float
    length_m: float
    from_m: float
    to_m: float

    def progress(self, track: Track, s_m) -> np.ndarray:
        """Fraction of the change done at arc length `s_m` (wrap-safe; < 0 before the start)."""
        return progress_delta(track, self.start_s_m, s_m) / self.length_m

    def offset(self, track: Track, s_m):
        """Reference offset (m) at arc length `s_m`."""
        return self.from_m + (self.to_m - self.from_m) * cosine_blend(self.progress(track, s_m))


def change_length_m(speed_mps: float, duration_s: float, min_length_m: float) -> float:
    """Length (m) of a lane change taking about `duration_s` at `speed_mps`."""
    return max(min_length_m, abs(speed_mps) * duration_s)
