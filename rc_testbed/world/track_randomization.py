"""Track randomisation for training: a new circuit per episode, as a pure function of a draw.

The rectangle gets new straight lengths, corner radius and lane width; a layout a
uniform scale and lane width (its sections keep their names and fractions, so a
task's `location` is the same place on every variant). Collection draws one per
episode (`CollectConfig.track_randomization`); the episode stores the track it got.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace
from typing import Any

import numpy as np

from rc_testbed.world.layout import scaled_layout
from rc_testbed.world.track import Track, TrackConfig


@dataclass(frozen=True)
class TrackRandomization:
    """Uniform ranges of `randomized_track` (one draw per episode)."""

    straight_x_m: tuple[float, float] = (12.0, 20.0)  # rectangle: long straights
    straight_y_m: tuple[float, float] = (4.0, 9.0)  # rectangle: short straights
    corner_radius_m: tuple[float, float] = (2.5, 4.0)  # rectangle: corners (above the widest lane)
    lane_width_m: tuple[float, float] = (0.8, 1.0)  # both kinds; a 0.3 m car still has room to pass
    layout_scale: tuple[float, float] = (0.9, 1.2)  # layout: uniform scale of the centre line

    def __post_init__(self) -> None:
        for f in fields(self):
            lo, hi = getattr(self, f.name)
            if not 0 < lo <= hi:
                raise ValueError(f"TrackRandomization.{f.name} must be an ordered pair > 0, got {(lo, hi)!r}")
        if self.corner_radius_m[0] <= self.lane_width_m[1]:
            raise ValueError("TrackRandomization: the smallest corner_radius_m must exceed the largest lane_width_m")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def randomized_track(track: Track, rng: np.random.Generator, spec: TrackRandomization = TrackRandomization()) -> Track:
    """A variant of `track` drawn from `rng`: the rectangle's dimensions, or a layout's size; lane width for both.

    Draws (in this order) straight_x, straight_y, corner radius, lane width for a
    rectangle; scale, lane width for a layout. Section names and fractions stay, so
    a task's location means the same place on every variant.
    """

    def u(pair: tuple[float, float]) -> float:
        return round(float(rng.uniform(*pair)), 3)  # to the mm: readable in episode attributes

    if isinstance(track, TrackConfig):
        return replace(
            track,
            straight_x_m=u(spec.straight_x_m),
            straight_y_m=u(spec.straight_y_m),
            corner_radius_m=u(spec.corner_radius_m),
            lane_width_m=u(spec.lane_width_m),
        )
    scale = u(spec.layout_scale)
    return scaled_layout(track, scale, lane_width_m=u(spec.lane_width_m))
