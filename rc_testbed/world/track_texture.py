"""The floor's appearance: asphalt, painted lane lines and an off-track carpet.

A camera policy learns from these marks, so they follow the paper's circuit:
solid white edge lines, a dashed centre line between the two lanes, and an
off-track surface of a clearly different colour and texture. The image is a pure
function of the track and a seed (fixed grain, so scenes look identical run to
run unless domain randomisation asks otherwise).
"""

from __future__ import annotations

import functools
from collections.abc import Iterable

import numpy as np

from rc_testbed.world.track import TrackConfig, project

ASPHALT_RGB = (0.34, 0.34, 0.36)
LINE_RGB = (0.95, 0.95, 0.92)
CARPET_RGB = (0.20, 0.42, 0.22)


def floor_extent_m(track: TrackConfig) -> tuple[float, float]:
    """Half sizes (x, y) of the floor plane that holds the track and its margin."""
    reach = track.corner_radius_m + track.half_width_m + track.margin_m
    return track.straight_x_m / 2 + reach, track.straight_y_m / 2 + reach


def rasterize_track(
    track: TrackConfig,
    px_per_m: float = 40.0,
    seed: int = 0,
    asphalt_rgb: Iterable[float] = ASPHALT_RGB,
    carpet_rgb: Iterable[float] = CARPET_RGB,
) -> np.ndarray:
    """RGB uint8 image (rows from +y at the top to -y, columns -x to +x) of the floor."""
    return _rasterize_cached(track, float(px_per_m), int(seed), tuple(asphalt_rgb), tuple(carpet_rgb)).copy()


@functools.lru_cache(maxsize=8)
def _rasterize_cached(
    track: TrackConfig, px_per_m: float, seed: int, asphalt_rgb: tuple[float, ...], carpet_rgb: tuple[float, ...]
) -> np.ndarray:
    half_x, half_y = floor_extent_m(track)
    width, height = int(round(2 * half_x * px_per_m)), int(round(2 * half_y * px_per_m))
    # Pixel centres in world coordinates; row 0 is the +y edge (image convention).
    xs = (np.arange(width) + 0.5) / px_per_m - half_x
    ys = half_y - (np.arange(height) + 0.5) / px_per_m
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
