"""The sky painted once per fisheye image from a table, instead of on every cube face.

MuJoCo draws its skybox as a textured sphere behind everything, on every pixel of
every face pass. On llvmpipe that repaint was about a third of a fisheye frame
(five faces per mount). A sky lies at infinity, so its colour depends only on the
world direction of a ray; the common sky (MuJoCo's `gradient` builtin, or any
horizon-symmetric texture) depends only on the ray's world z. For such a sky the
renderer draws the faces without it, reads which atlas pixels stayed empty (depth
buffer at the far plane), and paints those pixels with the sky colour of their
ray's world z before resampling: one table lookup per atlas pixel, the same
colour MuJoCo's pass would have drawn there (within a level; tested).

The table is not derived from the texture's layout: the renderer calibrates it by
drawing MuJoCo's own sky at a few mount orientations and binning colour by z
(`fit_sky_table`). The same samples show whether the sky really is a function of
z alone (`tables_agree`); if not, MuJoCo keeps drawing it on every face.
These functions are pure (numpy and OpenCV); the GL side lives in the renderer.
"""

from __future__ import annotations

import cv2
import numpy as np

N_BINS = 256  # over z in [-1, 1]: 0.45 deg of elevation per bin at the horizon
MIN_SAMPLES_PER_BIN = 4
AGREE_LEVELS = 1.5  # max bin-mean difference between orientations, 8-bit levels


def fit_sky_table(z: np.ndarray, colours: np.ndarray, n_bins: int = N_BINS) -> tuple[np.ndarray, np.ndarray]:
    """Mean colour per z bin: ((n_bins, 3) float, (n_bins,) sample counts).

    Bins with fewer than MIN_SAMPLES_PER_BIN samples are filled by linear
    interpolation between their filled neighbours (held constant past the ends).
    """
    z = np.asarray(z, float).reshape(-1)
    colours = np.asarray(colours, float).reshape(-1, 3)
    if z.shape[0] != colours.shape[0]:
        raise ValueError(f"z has {z.shape[0]} samples but colours has {colours.shape[0]}")
    idx = np.clip(((z + 1.0) * 0.5 * n_bins).astype(int), 0, n_bins - 1)
    counts = np.bincount(idx, minlength=n_bins)
    sums = np.stack([np.bincount(idx, weights=colours[:, c], minlength=n_bins) for c in range(3)], axis=1)
    filled = counts >= MIN_SAMPLES_PER_BIN
    if not filled.any():
        raise ValueError("no z bin has enough sky samples to fit a table")
    table = np.zeros((n_bins, 3))
    centres = np.arange(n_bins) + 0.5
    for c in range(3):
        means = sums[filled, c] / counts[filled]
        table[:, c] = np.interp(centres, centres[filled], means)
    return table, counts


def tables_agree(tables: list[tuple[np.ndarray, np.ndarray]], levels: float = AGREE_LEVELS) -> float:
    """Largest difference (8-bit levels) between any table and the first, over bins both sampled well.

    Inputs are `fit_sky_table` results from different mount orientations; a sky
    that depends on world z alone gives the same table from every orientation.
    """
    ref, ref_counts = tables[0]
    worst = 0.0
    for table, counts in tables[1:]:
        both = (ref_counts >= MIN_SAMPLES_PER_BIN) & (counts >= MIN_SAMPLES_PER_BIN)
        if both.any():
            worst = max(worst, float(np.abs(table[both] - ref[both]).max()))
    return worst


def lookup_table(table: np.ndarray) -> np.ndarray:
    """The fitted (n_bins, 3) table as (256, 1, 3) uint8 over `z_index(z)`: a user colour map for
    cv2.applyColorMap, which looks up all three channels in one pass."""
    n_bins = table.shape[0]
    z = np.arange(256) / 127.5 - 1.0
    position = (z + 1.0) * 0.5 * n_bins - 0.5  # in bin-centre units
    fine = np.stack([np.interp(position, np.arange(n_bins), table[:, c]) for c in range(3)], axis=-1)
    return np.ascontiguousarray(np.clip(np.rint(fine), 0, 255).astype(np.uint8)[:, None, :])


def z_index(z: np.ndarray) -> np.ndarray:
    """World z in [-1, 1] -> uint8 table index round(127.5 (z + 1)), same shape.

    z comes from dot products of unit vectors; rounding past the ends saturates
    (convertScaleAbs takes |.| before saturating, so z < -1 - 1/255 would fold back).
    """
    return cv2.convertScaleAbs(np.asarray(z, np.float32), alpha=127.5, beta=127.5)


def sky_image(lut: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Sky colour (H, W, 3) uint8 of rays whose world z is `z` (H, W), through `lookup_table`'s map."""
    # One colour-map lookup: about half the time of three one-channel cv2.LUTs and a merge,
    # which were about half that of one three-channel cv2.LUT; the same bytes.
    return cv2.applyColorMap(z_index(z), lut)


def level_mount(yaw_rad: float, pitch_rad: float) -> np.ndarray:
    """A mount rotation (3x3, columns = camera x, y, z in world) looking along yaw/pitch, +y towards world up."""
    forward = np.array([np.cos(yaw_rad) * np.cos(pitch_rad), np.sin(yaw_rad) * np.cos(pitch_rad), np.sin(pitch_rad)])
    x = np.cross(forward, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(x, forward)
    return np.stack([x, y, -forward], axis=1)  # the camera looks along its -z


# Orientations the calibration draws the sky at: elevations up to +-20 deg show the
# whole sphere through a 185 deg lens, three azimuths test the symmetry.
CALIBRATION_MOUNTS = tuple((yaw, pitch) for yaw in (0.0, 2.1, 4.2) for pitch in (0.0, 0.35, -0.35))
