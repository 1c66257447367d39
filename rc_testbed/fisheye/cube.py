"""Cube-face layout and lookup tables for a fisheye built from pinhole faces (pure, no GL).

A fisheye of up to 270 degrees is assembled from five 90 degree pinhole faces of
a cube around the optical centre: front, right, left, up, down. For 185 degrees the
side faces are only needed a little past their front half, so each side face is
rendered through an off-centre frustum that covers just that part, which roughly
halves its cost. Every face is rendered with `pad_px` extra pixels on its borders
so bilinear sampling at a face edge never reads a neighbouring face's pixels.

All faces of all mounts share one atlas (one offscreen buffer, one readback): one
band per mount, faces side by side, the up and down faces of a lens a little past
180 degrees stacked in one column (`columns`). Atlas coordinates here are OpenGL's: x right,
y *up* from the bottom row, which is the row order `mjr_readPixels` returns, so the
tables index the buffer exactly as read, with no flip.

Face frame: `forward` and `up` are unit vectors in the mount camera's frame (+x
right, +y up, looking along -z); face coordinates are a = d.right / d.forward and
b = d.up / d.forward (tan of the angles), with right = forward x up.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rc_testbed.fisheye.lens import FisheyeLens

MAX_FOV_DEG = 270.0  # beyond this a ray would need the back face


@dataclass(frozen=True)
class Face:
    """One pinhole face: orientation in the mount frame, extent in tan units, size in px."""

    name: str
    forward: tuple[float, float, float]
    up: tuple[float, float, float]
    a0: float  # left edge, tan units
    a1: float  # right edge
    b0: float  # bottom edge
    b1: float  # top edge
    width_px: int
    height_px: int

    @property
    def right(self) -> np.ndarray:
        return np.cross(np.asarray(self.forward, float), np.asarray(self.up, float))

    @property
    def px_per_tan(self) -> float:
        return self.width_px / (self.a1 - self.a0)


# (name, forward, up, which half of the face looks forward: the face coordinate,
# "a" or "b", and the sign of the extent that lies towards the optical axis -z).
_FACES = (
    ("front", (0.0, 0.0, -1.0), (0.0, 1.0, 0.0), None, 0),
    ("right", (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), "a", -1),
    ("left", (-1.0, 0.0, 0.0), (0.0, 1.0, 0.0), "a", +1),
    ("up", (0.0, 1.0, 0.0), (0.0, 0.0, 1.0), "b", -1),
    ("down", (0.0, -1.0, 0.0), (0.0, 0.0, -1.0), "b", +1),
)
# Two faces of equal width share an atlas column, one above the other, when the pair is at
# most this much taller than the tallest face (the trimmed up and down faces of a lens a
# little past 180 deg): the row of faces side by side left a fifth of the atlas undrawn,
# which is read back and sky-painted every frame all the same.
_STACK_SLACK = 1.15


def default_face_px(lens: FisheyeLens) -> int:
    """Face size (px over 90 deg) that matches the fisheye's resolution on its axis.

    A pinhole face of S px has S/2 px per radian at its centre; the fisheye has
    f px/rad there (more towards the face edges, where the pinhole is denser).
    """
    return int(math.ceil(2.0 * lens.f))


def make_faces(lens: FisheyeLens, face_px: int, pad_px: int = 1) -> list[Face]:
    """The faces needed for `lens`, each trimmed to the part of the cube the lens sees."""
    if lens.fov_deg > MAX_FOV_DEG:
        raise ValueError(f"cube-face fisheye supports fov_deg <= {MAX_FOV_DEG}, got {lens.fov_deg}")
    k = face_px / 2.0  # px per tan unit
    full_px = face_px + 2 * pad_px
    half = full_px / (2.0 * k)  # half extent of a padded face, tan units
    # How far a side face must reach past its centre line (theta = 90 deg) towards
    # the back, tan units: tan(theta_max - 90 deg) straight out, sqrt(2) times that
    # at the face's corners (azimuth 45 deg), where a side face still owns the ray.
    # Negative for lenses narrower than 180 deg.
    reach = math.tan(lens.theta_max_rad - math.pi / 2.0)
    reach *= math.sqrt(2.0) if reach > 0 else 1.0
    side_px = int(math.ceil((1.0 + reach) * k)) + 2 * pad_px
    side_px = max(1, min(full_px, side_px))
    faces = []
    for name, fwd, up, axis, sign in _FACES:
        if axis is None:
            a0, a1, b0, b1, w, h = -half, half, -half, half, full_px, full_px
        else:
            # Start at the forward edge of the face and extend side_px pixels back.
            lo, hi = (-half, -half + side_px / k) if sign < 0 else (half - side_px / k, half)
            if axis == "a":
                a0, a1, b0, b1, w, h = lo, hi, -half, half, side_px, full_px
            else:
                a0, a1, b0, b1, w, h = -half, half, lo, hi, full_px, side_px
        if lens.theta_max_rad <= math.pi / 4.0 and axis is not None:
            continue  # the front face alone covers lenses of 90 deg or less
        faces.append(Face(name, fwd, up, a0, a1, b0, b1, w, h))
    return faces


@dataclass(frozen=True)
class Viewport:
    """Where one face of one mount lies in the atlas, px (OpenGL: origin bottom-left)."""

    mount: int
    face: Face
    x: int
    y: int


def columns(faces: list[Face]) -> list[list[Face]]:
    """The faces in atlas columns, in order: a face goes on top of the previous column's single
    face when both are as wide and the two stay within `_STACK_SLACK` of the tallest face."""
    tallest = max(f.height_px for f in faces)
    cols: list[list[Face]] = []
    for f in faces:
        last = cols[-1] if cols else []
        if (
            len(last) == 1
            and last[0].width_px == f.width_px
            and last[0].height_px + f.height_px <= _STACK_SLACK * tallest
        ):
            last.append(f)
        else:
            cols.append([f])
    return cols


def layout(faces: list[Face], n_mounts: int) -> tuple[list[Viewport], int, int]:
    """Place every face of every mount in one atlas: one band of columns per mount.

    Faces keep their orientation (a face turned in the atlas rasterises its edges a hair
    differently). Returns (viewports, atlas_width_px, atlas_height_px).
    """
    cols = columns(faces)
    band_h = max(sum(f.height_px for f in col) for col in cols)
    width = sum(col[0].width_px for col in cols)
    viewports = []
    for m in range(n_mounts):
        x = 0
        for col in cols:
            y = m * band_h
            for f in col:
                viewports.append(Viewport(m, f, x, y))
                y += f.height_px
            x += col[0].width_px
    return viewports, width, n_mounts * band_h


def lookup_tables(lens: FisheyeLens, viewports: list[Viewport], n_mounts: int) -> tuple[np.ndarray, np.ndarray]:
    """Remap tables (map_x, map_y), each (n_mounts * size, size) float32, atlas px.

    Output row m * size + i, column j of the stacked fisheye images samples the
    atlas at (map_x, map_y) in cv2.remap's convention (integer = pixel centre).
    Pixels outside the image circle point far outside the atlas, so remap's
    constant border paints them black.
    """
    n = lens.size
    dirs = lens.unproject(lens.pixel_centres().reshape(-1, 2))  # (n*n, 3)
    inside = lens.inside_mask().reshape(-1)
    map_x = np.full((n_mounts, n * n), -1e4, np.float32)
    map_y = np.full((n_mounts, n * n), -1e4, np.float32)
    for m in range(n_mounts):
        vps = [vp for vp in viewports if vp.mount == m]
        fwd = np.array([vp.face.forward for vp in vps])  # (F, 3)
        # Each ray goes to the face it points most directly at.
        choice = np.argmax(dirs @ fwd.T, axis=1)
        for i, vp in enumerate(vps):
            sel = inside & (choice == i)
            d = dirs[sel]
            f = vp.face
            depth = d @ np.asarray(f.forward)
            a = (d @ f.right) / depth
            b = (d @ np.asarray(f.up)) / depth
            k = f.px_per_tan
            map_x[m, sel] = vp.x + (a - f.a0) * k - 0.5
            map_y[m, sel] = vp.y + (b - f.b0) * k - 0.5
    return map_x.reshape(n_mounts * n, n), map_y.reshape(n_mounts * n, n)


def atlas_directions(viewports: list[Viewport], width_px: int, height_px: int) -> np.ndarray:
    """Unit ray direction (mount frame) through every atlas pixel's centre, (height_px, width_px, 3) float32.

    Rows follow the atlas (OpenGL: row 0 at the bottom). Pixels that no viewport
    covers are 0. Every mount's block of rows holds the same directions.
    """
    dirs = np.zeros((height_px, width_px, 3), np.float32)
    for vp in viewports:
        f = vp.face
        k = f.px_per_tan
        a = f.a0 + (np.arange(f.width_px) + 0.5) / k
        b = f.b0 + (np.arange(f.height_px) + 0.5) / k
        rays = np.asarray(f.forward) + a[None, :, None] * f.right + b[:, None, None] * np.asarray(f.up)
        rays /= np.linalg.norm(rays, axis=-1, keepdims=True)
        dirs[vp.y : vp.y + f.height_px, vp.x : vp.x + f.width_px] = rays
    return dirs
