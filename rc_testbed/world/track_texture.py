"""The floor's appearance: asphalt, painted lane lines and an off-track carpet.

A camera policy learns from these marks, so they follow the paper's circuit:
solid white edge lines, a dashed centre line between the two lanes, and an
off-track surface of a clearly different colour and texture. The image is a pure
function of the track and a seed (fixed grain, so scenes look identical run to
run unless domain randomisation asks otherwise).

The rectangle's pixels are projected in closed form. A layout's million pixels
would take `project`'s nearest-sample search too long, so each sample claims the
pixels within a lane width of it (a z-buffer of distances), and only those
pixels are refined onto the centre line: the same (s, d) as `project`, exactly.
"""

from __future__ import annotations

import functools
from collections.abc import Iterable

import numpy as np

from rc_testbed.world.layout import TrackLayout
from rc_testbed.world.spline_path import refine_projection
from rc_testbed.world.track import Track, project

ASPHALT_RGB = (0.34, 0.34, 0.36)
LINE_RGB = (0.95, 0.95, 0.92)
CARPET_RGB = (0.20, 0.42, 0.22)


def floor_extent_m(track: Track) -> tuple[float, float]:
    """Half sizes (x, y) of the floor plane (centred on the origin) that holds the track and its margin."""
    if isinstance(track, TrackLayout):
        reach = track.half_width_m + track.margin_m
        return float(np.abs(track.path.x_m).max()) + reach, float(np.abs(track.path.y_m).max()) + reach
    reach = track.corner_radius_m + track.half_width_m + track.margin_m
    return track.straight_x_m / 2 + reach, track.straight_y_m / 2 + reach


def rasterize_track(
    track: Track,
    px_per_m: float = 40.0,
    seed: int = 0,
    asphalt_rgb: Iterable[float] = ASPHALT_RGB,
    carpet_rgb: Iterable[float] = CARPET_RGB,
) -> np.ndarray:
    """RGB uint8 image (rows from +y at the top to -y, columns -x to +x) of the floor."""
    return _rasterize_cached(track, float(px_per_m), int(seed), tuple(asphalt_rgb), tuple(carpet_rgb)).copy()


@functools.lru_cache(maxsize=8)
def _rasterize_cached(
    track: Track, px_per_m: float, seed: int, asphalt_rgb: tuple[float, ...], carpet_rgb: tuple[float, ...]
) -> np.ndarray:
    half_x, half_y = floor_extent_m(track)
    width, height = int(round(2 * half_x * px_per_m)), int(round(2 * half_y * px_per_m))
    # Pixel centres in world coordinates; row 0 is the +y edge (image convention).
    xs = (np.arange(width) + 0.5) / px_per_m - half_x
    ys = half_y - (np.arange(height) + 0.5) / px_per_m
    if isinstance(track, TrackLayout):
        s, d = _layout_coordinates(track, xs, ys)
    else:
        gx, gy = np.meshgrid(xs, ys)
        s, d = project(track, gx.ravel(), gy.ravel())
        s, d = s.reshape(gx.shape), d.reshape(gx.shape)

    rng = np.random.default_rng(seed)
    # Fine grain plus slow blotches: texture the network can use to sense motion.
    grain = rng.normal(0.0, 0.035, size=(height, width))
    blotch: np.ndarray = rng.normal(0.0, 1.0, size=(height // 16 + 2, width // 16 + 2))
    blotch = np.kron(blotch, np.ones((16, 16)))[:height, :width] * 0.02
    shade = (grain + blotch)[..., None]

    on_asphalt = np.abs(d) <= track.half_width_m
    image = np.where(on_asphalt[..., None], np.array(asphalt_rgb), np.array(carpet_rgb)) + shade

    half_line = 0.5 * track.line_width_m
    edge = np.abs(np.abs(d) - (track.half_width_m - half_line)) <= half_line
    dash = (np.abs(d) <= half_line) & (np.mod(s, 2 * track.dash_length_m) < track.dash_length_m)
    image[edge | dash] = np.array(LINE_RGB)
    return (np.clip(image, 0.0, 1.0) * 255).astype(np.uint8)


def _layout_coordinates(track: TrackLayout, xs: np.ndarray, ys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(s, d) of every pixel centre within reach of the track; d = inf (carpet) elsewhere."""
    path = track.path
    px_per_m = 1.0 / (xs[1] - xs[0])
    # Any pixel on the asphalt has a sample within this distance of it.
    reach = track.half_width_m + path.spacing_m
    r = int(np.ceil(reach * px_per_m)) + 1
    best = np.full((len(ys), len(xs)), np.inf)
    nearest = np.zeros(best.shape, dtype=int)
    cols = np.rint((path.x_m[:-1] - xs[0]) * px_per_m).astype(int)
    rows = np.rint((ys[0] - path.y_m[:-1]) * px_per_m).astype(int)
    for i, (col, row) in enumerate(zip(cols, rows)):
        r0, r1, c0, c1 = max(row - r, 0), min(row + r + 1, len(ys)), max(col - r, 0), min(col + r + 1, len(xs))
        dist2 = (xs[None, c0:c1] - path.x_m[i]) ** 2 + (ys[r0:r1, None] - path.y_m[i]) ** 2
        window, claim = best[r0:r1, c0:c1], nearest[r0:r1, c0:c1]
        closer = dist2 < window
        window[closer], claim[closer] = dist2[closer], i
    rows_in, cols_in = np.nonzero(best <= reach**2)
    s_in, d_in = refine_projection(path, xs[cols_in], ys[rows_in], nearest[rows_in, cols_in] * path.spacing_m)
    s, d = np.zeros(best.shape), np.full(best.shape, np.inf)
    s[rows_in, cols_in], d[rows_in, cols_in] = s_in, d_in
    return s, d
