"""Track coordinates of one pose in plain floats: the per-step hot path of every task.

`track.track_coordinates` works on arrays; called on one car's pose it spends about
0.15 ms in numpy overhead (nine masked pieces, broadcasting, wrapping), which was most
of a control step's Python cost: each step projects every car two or three times
(its state, the expert's prediction). For the rectangle the same closed forms are
evaluated here with `math` on floats, the pieces built once per track; the results
equal the array version's (tests/test_world_track_point.py compares them on random poses,
corners, seams and piece boundaries included). A layout goes to track.py, whose own float
path for one pose is world/spline_path.py.
"""

from __future__ import annotations

import functools
import math

from rc_testbed.world.track import Track, TrackConfig, centerline, project, track_coordinates

_HALF_PI = 0.5 * math.pi
_TWO_PI = 2.0 * math.pi

# One piece: (is_line, start s, length, px or cx, py or cy, ux or angle0, uy (lines)).
_Piece = tuple[bool, float, float, float, float, float, float]


@functools.lru_cache(maxsize=64)
def _pieces(track: TrackConfig) -> tuple[_Piece, ...]:
    """The nine pieces of the rounded rectangle (track._segments), with their start arc lengths."""
    a, b, r = track.straight_x_m / 2, track.straight_y_m / 2, track.corner_radius_m
    quarter = _HALF_PI * r
    raw = [
        (True, a, 0.0, -b - r, 1.0, 0.0),
        (False, quarter, a, -b, -_HALF_PI, 0.0),
        (True, 2 * b, a + r, -b, 0.0, 1.0),
        (False, quarter, a, b, 0.0, 0.0),
        (True, 2 * a, a, b + r, -1.0, 0.0),
        (False, quarter, -a, b, _HALF_PI, 0.0),
        (True, 2 * b, -a - r, b, 0.0, -1.0),
        (False, quarter, -a, -b, math.pi, 0.0),
        (True, a, -a, -b - r, 1.0, 0.0),
    ]
    pieces, start = [], 0.0
    for is_line, length, p, q, u, v in raw:
        pieces.append((is_line, start, length, p, q, u, v))
        start += length
    return tuple(pieces)


def wrap(angle: float) -> float:
    """An angle (rad) wrapped to (-pi, pi], as track.wrap_angle."""
    return math.pi - (math.pi - angle) % _TWO_PI


def project_point(track: Track, x: float, y: float) -> tuple[float, float]:
    """(s, d) of one point: `track.project` in floats (the nearest piece, the earlier one on a tie)."""
    if not isinstance(track, TrackConfig):
        s_array, d_array = project(track, x, y)
        return float(s_array), float(d_array)
    s, d = _nearest(_candidates(track, x, y), track.corner_radius_m, x, y)
    return s % track.length_m, d


def _candidates(track: TrackConfig, x: float, y: float) -> tuple[_Piece, ...]:
    """The pieces that can be nearest to (x, y), in lap order: a superset of the nearest one.

    Outside the core rectangle (|x| <= a, |y| <= b) the centre line's nearest point lies
    on the piece whose band or corner holds the point: the bottom or top straight
    where |x| <= a, a side where |y| <= b, the corner's arc otherwise (the curve is
    convex, and no point outside the core is equidistant from two pieces but on
    those borders). Near a border both pieces are kept, within a margin that grows
    with the distance, since far away two distances differ by less than a rounding
    error well before the border; inside the core, every piece is.
    """
    pieces = _pieces(track)
    a, b = 0.5 * track.straight_x_m, 0.5 * track.straight_y_m
    margin = 1e-6 * (1.0 + abs(x) + abs(y))
    band_x, band_y = -a - margin <= x <= a + margin, -b - margin <= y <= b + margin
    if band_x and band_y:
        return pieces
    east, west = x > a - margin, x < -a + margin
    south, north = y < -b + margin, y > b - margin
    keep = (
        band_x and south and x > -margin,  # bottom straight, first half (the lap starts at x = 0)
        east and south,
        east and band_y,
        east and north,
        band_x and north,
        west and north,
        west and band_y,
        west and south,
        band_x and south and x < margin,  # bottom straight, second half
    )
    return tuple(piece for piece, kept in zip(pieces, keep) if kept)


def _nearest(pieces: tuple[_Piece, ...], r: float, x: float, y: float) -> tuple[float, float]:
    """(s before the lap wrap, d) on the nearest of `pieces`, the earlier one on a tie."""
    best, s, d = math.inf, 0.0, 0.0
    for is_line, start, length, p, q, u, v in pieces:
        if is_line:
            along = min(max((x - p) * u + (y - q) * v, 0.0), length)
            lateral = -(x - p) * v + (y - q) * u
            dist = math.hypot((x - p) - along * u, (y - q) - along * v)
        else:
            rel = wrap(math.atan2(y - q, x - p) - u)
            sweep = min(max(rel, 0.0), _HALF_PI)
            along = r * sweep
            dist = math.hypot(x - (p + r * math.cos(u + sweep)), y - (q + r * math.sin(u + sweep)))
            lateral = r - math.hypot(x - p, y - q)
        if dist < best:
            best, s, d = dist, start + along, lateral
    return s, d


def centerline_point(track: Track, s: float, d: float = 0.0) -> tuple[float, float, float, float]:
    """(x, y, heading, curvature) at arc length `s` and offset `d`: `track.centerline` in floats."""
    if not isinstance(track, TrackConfig):
        x, y, h, k = centerline(track, s, d)
        return float(x), float(y), float(h), float(k)
    s %= track.length_m
    r = track.corner_radius_m
    out = (0.0, 0.0, 0.0, 0.0)
    # The piece whose [start, start + length) holds s (lines a hair longer); the later one wins, as there.
    for is_line, start, length, p, q, u, v in _pieces(track):
        if s >= start and s < start + length + (1e-12 if is_line else 0.0):
            local = s - start
            if is_line:
                hx, hy, heading, curvature = p + u * local, q + v * local, math.atan2(v, u), 0.0
            else:
                angle = u + local / r
                hx, hy, heading, curvature = (
                    p + r * math.cos(angle),
                    q + r * math.sin(angle),
                    angle + _HALF_PI,
                    1.0 / (r - d),
                )
            out = (hx - math.sin(heading) * d, hy + math.cos(heading) * d, wrap(heading), curvature)
    return out


def pose_coordinates(track: Track, x: float, y: float, yaw: float) -> tuple[float, float, float, float]:
    """(s, d, heading_error, curvature) of one pose: `track_coordinates` in floats."""
    if not isinstance(track, TrackConfig):
        s_a, d_a, e_a, k_a = track_coordinates(track, x, y, yaw)
        return float(s_a), float(d_a), float(e_a), float(k_a)
    s, d = project_point(track, x, y)
    _, _, heading, curvature = centerline_point(track, s, d)
    return s, d, wrap(yaw - heading), curvature
