"""Geometry of the two-lane rectangular circuit, as pure functions.

The centre line is a rounded rectangle: the Minkowski sum of a core rectangle
(`straight_x_m` by `straight_y_m`, centred on the origin) and a disc of radius
`corner_radius_m`. Cars drive counter-clockwise. Arc length `s` starts at the
middle of the bottom straight (x = 0, y < 0) and grows in the driving direction.

Track coordinates of a point:
  s        arc length of the nearest centre-line point, metres, in [0, length)
  d        signed lateral offset from the centre line, metres, positive to the
           left of the driving direction (towards the infield)
Lanes: `LANE_INNER` (left of the centre line, d > 0) and `LANE_OUTER` (d < 0).

Every function takes a `Track`: this rectangle (`TrackConfig`, exact closed forms,
the paper's circuit) or a `TrackLayout` (world/layout.py: a centre line read from
a file, sampled every 5 cm), with the same conventions for both.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields
from typing import Any, cast, overload

import numpy as np
import numpy.typing as npt

from rc_testbed.world.layout import TrackLayout, kind_runs, load_layout, scaled_layout
from rc_testbed.world.spline_path import path_point, point_at, project_on_path, project_point

LANE_INNER = 0
LANE_OUTER = 1
LANES = (LANE_INNER, LANE_OUTER)

# One piece of the centre line: (kind, length, (point, direction (ux, uy) of a line or start angle of an arc)).
_Segment = tuple[str, float, tuple[tuple[float, float], Any]]


@dataclass(frozen=True)
class TrackConfig:
    """Dimensions of the circuit. Defaults fit a sports hall, as the paper's indoor track."""

    straight_x_m: float = 16.0  # length of the long (bottom/top) straights
    straight_y_m: float = 7.0  # length of the short (left/right) straights
    corner_radius_m: float = 3.0  # radius of the centre line in the corners
    lane_width_m: float = 0.9  # one lane; a 0.28 m car leaves room to pass
    line_width_m: float = 0.05  # painted lines (edges solid, centre dashed)
    dash_length_m: float = 0.6  # centre-line dash and gap length
    margin_m: float = 2.5  # off-track floor beyond the outer edge

    def __post_init__(self) -> None:
        if min(self.straight_x_m, self.straight_y_m) < 0:
            raise ValueError("straight lengths must be >= 0")
        if self.corner_radius_m <= self.lane_width_m:
            raise ValueError(
                f"corner_radius_m ({self.corner_radius_m}) must exceed lane_width_m "
                f"({self.lane_width_m}) so the inner edge keeps a positive radius"
            )
        if self.lane_width_m <= 0 or self.line_width_m <= 0:
            raise ValueError("lane_width_m and line_width_m must be > 0")

    @property
    def half_width_m(self) -> float:
        """Distance from the centre line to either track edge."""
        return self.lane_width_m

    @property
    def length_m(self) -> float:
        """Centre-line lap length."""
        return 2 * (self.straight_x_m + self.straight_y_m) + 2 * np.pi * self.corner_radius_m

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


# A circuit: the rounded rectangle, or a layout read from a file.
Track = TrackConfig | TrackLayout
RECTANGLE = "rectangle"  # the track name that means the default TrackConfig


def make_track(value: Track | str | Mapping[str, Any] | None) -> Track:
    """The track a task keyword names.

    None or "rectangle": the paper's rectangle; another string: a shipped layout name
    or a .toml/.csv path; a dict: {"layout": name or path, "scale": factor (optional),
    **layout fields to override}, a layout's `to_dict()`, or `TrackConfig` fields.
    """
    if value is None:
        return TrackConfig()
    if isinstance(value, (TrackConfig, TrackLayout)):
        return value
    if isinstance(value, str):
        return TrackConfig() if value == RECTANGLE else load_layout(value)
    if isinstance(value, Mapping):
        return track_from_dict(value)
    raise TypeError(f"track must be a name, a layout file, a dict or a TrackConfig, got {value!r}")


def track_from_dict(data: Mapping[str, Any]) -> Track:
    """Inverse of `to_dict` for both kinds of track (as stored beside every episode), plus {"layout": ...}."""
    if "layout" in data:
        overrides = {k: v for k, v in data.items() if k not in ("layout", "scale")}
        layout = load_layout(str(data["layout"]), **overrides)
        return scaled_layout(layout, float(data["scale"])) if "scale" in data else layout
    if "points" in data:
        return TrackLayout.from_dict(dict(data))
    known = {f.name for f in fields(TrackConfig)}
    unknown = sorted(set(data) - known)
    if unknown:
        raise TypeError(
            f"unknown track field(s) {unknown}; a rectangle takes {sorted(known)}, a layout file {{'layout': name}}"
        )
    return TrackConfig(**data)


def lane_center_offset(track: Track, lane: int) -> float:
    """Lateral offset (m) of a lane's centre line."""
    if lane not in LANES:
        raise ValueError(f"lane must be one of {LANES} (LANE_INNER, LANE_OUTER), got {lane!r}")
    return 0.5 * track.lane_width_m if lane == LANE_INNER else -0.5 * track.lane_width_m


def _segments(track: TrackConfig) -> list[_Segment]:
    """The 8 pieces of the centre line in driving order, as (kind, length, data).

    Straights carry (start point, direction); arcs carry (centre, start angle).
    The lap starts half-way along the bottom straight, so the first and last
    pieces are the two halves of it.
    """
    a, b, r = track.straight_x_m / 2, track.straight_y_m / 2, track.corner_radius_m
    quarter = 0.5 * np.pi * r
    return [
        ("line", a, ((0.0, -b - r), (1.0, 0.0))),
        ("arc", quarter, ((a, -b), -0.5 * np.pi)),
        ("line", 2 * b, ((a + r, -b), (0.0, 1.0))),
        ("arc", quarter, ((a, b), 0.0)),
        ("line", 2 * a, ((a, b + r), (-1.0, 0.0))),
        ("arc", quarter, ((-a, b), 0.5 * np.pi)),
        ("line", 2 * b, ((-a - r, b), (0.0, -1.0))),
        ("arc", quarter, ((-a, -b), np.pi)),
        ("line", a, ((-a, -b - r), (1.0, 0.0))),
    ]


def centerline(
    track: Track, s: npt.ArrayLike, d: npt.ArrayLike = 0.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Point at arc length `s` (m) and lateral offset `d` (m).

    Returns (x, y, heading, curvature) arrays, where heading (rad) is the driving
    direction and curvature (1/m) is that of the offset path (1 / (R - d) in the
    rectangle's corners, 0 on straights; k / (1 - k d) on a layout whose centre
    line has curvature k). `s` wraps around the lap.
    """
    if isinstance(track, TrackLayout):
        return _layout_centerline(track, s, d)
    s = cast(np.ndarray, np.mod(np.asarray(s, dtype=float), track.length_m))
    d = np.broadcast_to(np.asarray(d, dtype=float), s.shape)
    x, y, heading, curvature = (np.zeros(s.shape) for _ in range(4))
    start = 0.0
    r = track.corner_radius_m
    for kind, length, data in _segments(track):
        mask = (s >= start) & (s < start + length + (1e-12 if kind == "line" else 0.0))
        local = s[mask] - start
        if kind == "line":
            (px, py), (ux, uy) = data
            hx, hy = px + ux * local, py + uy * local
            h = np.full(local.shape, np.arctan2(uy, ux))
            k = np.zeros(local.shape)
        else:
            (cx, cy), angle0 = data
            angle = angle0 + local / r
            hx, hy = cx + r * np.cos(angle), cy + r * np.sin(angle)
            h = angle + 0.5 * np.pi
            k = 1.0 / (r - d[mask])
        # Left normal of the driving direction.
        nx, ny = -np.sin(h), np.cos(h)
        x[mask], y[mask] = hx + nx * d[mask], hy + ny * d[mask]
        heading[mask], curvature[mask] = wrap_angle(h), k
        start += length
    return x, y, heading, curvature


def project(track: Track, x: npt.ArrayLike, y: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Track coordinates (s, d) of world points (m): the nearest centre-line point.

    Rectangle: exact, each of the nine pieces of the centre line (straights and
    quarter arcs) is projected onto in closed form and the nearest one wins.
    Layout: the nearest sample, then Newton's method onto the interpolated centre
    line, so `centerline(track, *project(track, x, y))` returns (x, y).
    """
    if isinstance(track, TrackLayout):
        return _layout_project(track, x, y)
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    r = track.corner_radius_m
    best_dist = np.full(x.shape, np.inf)
    best_s, best_d = np.zeros(x.shape), np.zeros(x.shape)
    start = 0.0
    for kind, length, data in _segments(track):
        if kind == "line":
            (px, py), (ux, uy) = data
            along = np.clip((x - px) * ux + (y - py) * uy, 0.0, length)
            lateral = -(x - px) * uy + (y - py) * ux  # left of the direction is positive
            dist = np.hypot((x - px) - along * ux, (y - py) - along * uy)
        else:
            (cx, cy), angle0 = data
            rel = wrap_angle(np.arctan2(y - cy, x - cx) - angle0)
            sweep = np.clip(rel, 0.0, 0.5 * np.pi)
            along = r * sweep
            qx, qy = cx + r * np.cos(angle0 + sweep), cy + r * np.sin(angle0 + sweep)
            dist = np.hypot(x - qx, y - qy)
            lateral = r - np.hypot(x - cx, y - cy)
        better = dist < best_dist
        best_dist = np.where(better, dist, best_dist)
        best_s = np.where(better, start + along, best_s)
        best_d = np.where(better, lateral, best_d)
        start += length
    return np.mod(best_s, track.length_m), best_d


def track_coordinates(
    track: Track, x: npt.ArrayLike, y: npt.ArrayLike, yaw: npt.ArrayLike
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(s, d, heading_error, curvature) of poses; heading error in (-pi, pi]."""
    s, d = project(track, x, y)
    _, _, heading, curvature = centerline(track, s, d)
    return s, d, wrap_angle(np.asarray(yaw, dtype=float) - heading), curvature


def wrap_angle(angle: npt.ArrayLike) -> np.ndarray:
    """Wrap angles (rad) to (-pi, pi]."""
    angle = np.asarray(angle, dtype=float)
    wrapped: np.ndarray = np.pi - np.mod(np.pi - angle, 2 * np.pi)
    return wrapped


def progress_delta(track: Track, s_prev: npt.ArrayLike, s_now: npt.ArrayLike) -> np.ndarray:
    """Signed arc length travelled between two projections, safe across the lap wrap.

    Positive forward, negative backwards; assumes less than half a lap per call.
    """
    half = 0.5 * track.length_m
    delta: np.ndarray = np.mod(np.asarray(s_now) - np.asarray(s_prev) + half, track.length_m) - half
    return delta


def progress_delta_m(track: Track, s_prev: float, s_now: float) -> float:
    """`progress_delta` of one car in floats (Python's % and numpy's mod agree bit for bit)."""
    length = track.length_m
    half = 0.5 * length
    return (s_now - s_prev + half) % length - half


def gap_ahead(track: Track, s_from: npt.ArrayLike, s_to: npt.ArrayLike) -> np.ndarray:
    """Arc length (m) from `s_from` forward to `s_to`, in [0, length)."""
    gap: np.ndarray = np.mod(np.asarray(s_to) - np.asarray(s_from), track.length_m)
    return gap


@overload
def in_lane(track: Track, d: float, lane: int, car_half_width_m: float = 0.0) -> bool: ...
@overload
def in_lane(track: Track, d: npt.ArrayLike, lane: int, car_half_width_m: float = 0.0) -> np.ndarray: ...
def in_lane(track: Track, d: npt.ArrayLike, lane: int, car_half_width_m: float = 0.0) -> bool | np.ndarray:
    """True where a car centred at offset `d` lies wholly inside `lane` (a bool for a float)."""
    centre = lane_center_offset(track, lane)
    limit = 0.5 * track.lane_width_m - car_half_width_m
    if isinstance(d, float):  # one car per step: no arrays
        return abs(d - centre) <= limit
    inside: np.ndarray = np.abs(np.asarray(d) - centre) <= limit
    return inside


@overload
def on_track(track: Track, d: float, car_half_width_m: float = 0.0) -> bool: ...
@overload
def on_track(track: Track, d: npt.ArrayLike, car_half_width_m: float = 0.0) -> np.ndarray: ...
def on_track(track: Track, d: npt.ArrayLike, car_half_width_m: float = 0.0) -> bool | np.ndarray:
    """True where a car centred at offset `d` has some part on the track surface (a bool for a float)."""
    limit = track.half_width_m + car_half_width_m
    if isinstance(d, float):
        return abs(d) <= limit
    on: np.ndarray = np.abs(np.asarray(d)) <= limit
    return on


def segment_kind(track: Track, s: npt.ArrayLike) -> np.ndarray:
    """'straight' or 'corner' for arc lengths `s` (vectorised, returns an array of str).

    Rectangle: the arcs. Layout: stretches whose centre-line radius is under
    1 / layout.CORNER_CURVATURE_1PM (10 m), as `layout.classify_samples` finds them.
    """
    if isinstance(track, TrackLayout):
        return track.kind_at(s)
    _, _, _, k = centerline(track, s)
    return np.where(k > 0, "corner", "straight")


def straight_midpoints(track: Track) -> dict[str, float]:
    """Arc length of the middle of each straight, keyed by name (a layout's straight sections)."""
    if isinstance(track, TrackLayout):
        return _layout_places(track, "straight")
    starts = _cumulative_starts(track)
    return {
        "bottom": 0.0,
        "right": starts[2] + track.straight_y_m / 2,
        "top": starts[4] + track.straight_x_m / 2,
        "left": starts[6] + track.straight_y_m / 2,
    }


def corner_midpoints(track: Track) -> dict[str, float]:
    """Arc length of the apex (middle) of each corner, keyed by name (a layout's corner sections)."""
    if isinstance(track, TrackLayout):
        return _layout_places(track, "corner")
    starts = _cumulative_starts(track)
    q = 0.25 * np.pi * track.corner_radius_m
    return {
        "bottom_right": starts[1] + q,
        "top_right": starts[3] + q,
        "top_left": starts[5] + q,
        "bottom_left": starts[7] + q,
    }


def corner_entries(track: Track) -> np.ndarray:
    """Arc length where each corner begins, in driving order."""
    if isinstance(track, TrackLayout):
        path = track.path
        runs = kind_runs(track.corner_flags)
        return np.array([np.mod(a * path.spacing_m, path.length_m) for kind, a, _ in runs if kind == "corner"])
    starts = _cumulative_starts(track)
    return np.array([starts[1], starts[3], starts[5], starts[7]])


def _cumulative_starts(track: TrackConfig) -> list[float]:
    starts: list[float] = []
    total = 0.0
    for _, length, _ in _segments(track):
        starts.append(total)
        total += length
    return starts


# ----- layouts: the same functions on a sampled centre line ------------------------------


def _layout_centerline(
    track: TrackLayout, s: npt.ArrayLike, d: npt.ArrayLike
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    if np.ndim(s) == 0 and np.ndim(d) == 0:  # one pose: floats (a control step's hot path)
        d_f = float(cast(float, d))
        x0, y0, h, k, _, _ = point_at(track.path, float(cast(float, s)))
        point = (
            x0 - math.sin(h) * d_f,
            y0 + math.cos(h) * d_f,
            math.pi - (math.pi - h) % (2 * math.pi),
            k / (1.0 - k * d_f),
        )
        return cast(tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray], tuple(np.asarray(v) for v in point))
    s_arr, d_arr = np.broadcast_arrays(np.asarray(s, dtype=float), np.asarray(d, dtype=float))
    x, y, heading, k_arr, _, _ = path_point(track.path, s_arr.ravel())
    d_flat = d_arr.ravel()
    x, y = x - np.sin(heading) * d_flat, y + np.cos(heading) * d_flat
    curvature = k_arr / (1.0 - k_arr * d_flat)
    shape = s_arr.shape
    return x.reshape(shape), y.reshape(shape), wrap_angle(heading).reshape(shape), curvature.reshape(shape)


def _layout_project(track: TrackLayout, x: npt.ArrayLike, y: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    if np.ndim(x) == 0 and np.ndim(y) == 0:
        s_f, d_f = project_point(track.path, float(cast(float, x)), float(cast(float, y)))
        return np.asarray(s_f), np.asarray(d_f)
    x_arr, y_arr = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
    s, d = project_on_path(track.path, x_arr.ravel(), y_arr.ravel())
    return s.reshape(x_arr.shape), d.reshape(x_arr.shape)


def _layout_places(track: TrackLayout, kind: str) -> dict[str, float]:
    return {name: fraction * track.length_m for name, k, fraction in track.sections if k == kind}
