"""Which scene geoms a cube face can see: conservative frustum culling (pure numpy, no GL).

mjr_render draws every geom of the scene in every pass; on llvmpipe each drawn
geom costs vertex work and, if it is near the camera, a lot of fill, so five
cube faces pay five times for geoms that most faces never show (the car's own
body under the camera, the other car). A finite plane is culled by its rectangle
(a box of no height: the floor in a face that looks up); an infinite one is never.
These tests only ever say "invisible" when a geom's bounding volumes lie wholly
outside a face's frustum, so skipping those geoms leaves the image unchanged.
They ignore shadows and reflections, which can bring off-screen geoms on screen:
callers must not cull when either is on.

The frusta are built in the mount camera's frame (origin at the camera, +x right,
+y up, looking along -z), where the faces never move, once; each frame the renderer
brings those 30 planes into the world frame rather than every geom into the mount's
(the tests hold in any frame, as long as planes and geoms share it). A face is given, as in
cube.Face, by its forward and up unit vectors, its extent in tan units (a0, a1
along right = forward x up; b0, b1 along up) and the near and far distances.
"""

from __future__ import annotations

import numpy as np


def frustum_planes(
    forward: np.ndarray, up: np.ndarray, extents: np.ndarray, near: float, far: float
) -> tuple[np.ndarray, np.ndarray]:
    """Outward unit normals (F, 6, 3) and offsets (F, 6) of each face's frustum planes.

    A point q is outside plane k of face f when normals[f, k] . q + offsets[f, k] > 0;
    a sphere of radius rho is wholly outside when that exceeds rho.
    `forward`, `up`: (F, 3); `extents`: (F, 4) rows (a0, a1, b0, b1).
    """
    forward, up = np.asarray(forward, float), np.asarray(up, float)
    right = np.cross(forward, up)
    a0, a1, b0, b1 = (np.asarray(extents, float)[:, i : i + 1] for i in range(4))
    # The side plane x = a z (x along right, z along forward) has outward normal
    # (right - a forward) / sqrt(1 + a^2) on the right edge, the negation on the left.
    sides = [
        (right - a1 * forward) / np.sqrt(1.0 + a1**2),
        (a0 * forward - right) / np.sqrt(1.0 + a0**2),
        (up - b1 * forward) / np.sqrt(1.0 + b1**2),
        (b0 * forward - up) / np.sqrt(1.0 + b0**2),
        -forward,  # nearer than the near plane
        forward,  # beyond the far plane
    ]
    normals = np.stack(sides, axis=1)  # (F, 6, 3)
    offsets = np.zeros(normals.shape[:2])
    offsets[:, 4] = near
    offsets[:, 5] = -far
    return normals, offsets


def geom_columns(centres: np.ndarray, axes: np.ndarray) -> np.ndarray:
    """(3, 4G): the geoms' centres (G, 3) as columns, then each geom's three box axes (G, 3, 3,
    columns = the axes) as columns, geom by geom: one matrix product projects them all on a plane."""
    centres, axes = np.asarray(centres, float), np.asarray(axes, float)
    return np.concatenate([centres.T, axes.transpose(1, 0, 2).reshape(3, -1)], axis=1)


def half_size_matrix(half_sizes: np.ndarray) -> np.ndarray:
    """(3G, G): column g holds geom g's box half sizes (G, 3) in its three rows of geom_columns' axes."""
    half_sizes = np.asarray(half_sizes, float)
    n = len(half_sizes)
    matrix = np.zeros((3 * n, n))
    matrix[np.arange(3 * n), np.repeat(np.arange(n), 3)] = half_sizes.reshape(-1)
    return matrix


def columns_visible(
    normals: np.ndarray, offsets: np.ndarray, columns: np.ndarray, half_sizes: np.ndarray, radii: np.ndarray
) -> np.ndarray:
    """bounds_visible for geoms given as geom_columns and half_size_matrix: (F, G) bool.

    Two matrix products test every plane against every geom's sphere and box, where a
    broadcast product over the geoms' axes costs many numpy calls a frame.
    """
    f, k, _ = normals.shape
    n = columns.shape[1] // 4
    projections = normals.reshape(f * k, 3) @ columns  # (F*6, 4G): centres, then box axes
    dist = projections[:, :n] + offsets.reshape(f * k, 1)
    extent = np.minimum(np.abs(projections[:, n:]) @ half_sizes, radii)  # the smaller of box and sphere
    visible: np.ndarray = ~(dist > extent).reshape(f, k, n).any(axis=1)
    return visible


def bounds_visible(
    normals: np.ndarray,
    offsets: np.ndarray,
    centres: np.ndarray,
    radii: np.ndarray,
    axes: np.ndarray,
    half_sizes: np.ndarray,
) -> np.ndarray:
    """(F, G) bool: may geom g appear in face f?

    Each geom is bounded twice about its centre (G, 3): by a sphere of `radii` (G,) and
    by an oriented box with `axes` (G, 3, 3, columns = the box's axes) and `half_sizes`
    (G, 3). A geom is wholly outside a plane when its centre lies further out than the
    smaller of the two bounds' extents towards that plane (for the box, the sum over its
    axes of half size times |normal . axis|). The box is what culls a flat or long geom
    (a car's body shell, a wheel) whose sphere reaches far beyond it; for a geom without
    one, half sizes equal to its radius give a cube around the sphere, never the smaller.
    """
    return columns_visible(
        np.asarray(normals, float),
        np.asarray(offsets, float),
        geom_columns(centres, axes),
        half_size_matrix(half_sizes),
        np.asarray(radii, float),
    )
