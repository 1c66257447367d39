"""A closed centre line as a periodic cubic spline, sampled uniformly in arc length.

The points are joined by the interpolating periodic cubic spline with the chord
length as its parameter (its heading and curvature are continuous all round, the
seam included; numpy only, the cyclic tridiagonal system solved by Sherman-Morrison).
The spline is resampled every ~5 cm of arc length. Between samples the centre line
is the cubic Hermite curve through the samples and their unit tangents, with
heading and curvature interpolated linearly; projection finds the nearest sample
and then the foot point on that curve by Newton's method, so projecting a point of
`path_point` gives its arc length back to rounding error.

One point at a time (a car's pose, every control step) the same formulas run on
Python floats (`point_at`, `project_point`): numpy's per-call overhead on
one-element arrays would cost several times as much.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

Array = npt.NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class SampledPath:
    """The centre line resampled uniformly in arc length; index N (the last) repeats sample 0 a lap on."""

    s_m: Array  # (N + 1,) 0, ds, ..., length
    x_m: Array  # (N + 1,)
    y_m: Array  # (N + 1,)
    heading_rad: Array  # (N + 1,) unwrapped: the last is the first + 2 pi
    curvature_1pm: Array  # (N + 1,) signed, positive turning left

    @property
    def length_m(self) -> float:
        return float(self.s_m[-1])

    @property
    def spacing_m(self) -> float:
        return float(self.s_m[1])

    @property
    def n(self) -> int:
        """Number of distinct samples (the closing one excluded)."""
        return len(self.s_m) - 1

    @functools.cached_property
    def lists(self) -> tuple[list[float], list[float], list[float], list[float]]:
        """x, y, heading, curvature as Python lists, for the one-point functions."""
        return self.x_m.tolist(), self.y_m.tolist(), self.heading_rad.tolist(), self.curvature_1pm.tolist()


def sample_spline(points: tuple[tuple[float, float], ...], spacing_m: float) -> SampledPath:
    """The periodic cubic spline through `points`, resampled every ~`spacing_m` of arc length."""
    p = np.asarray(points, dtype=float)  # (n, 2)
    chord = np.linalg.norm(np.roll(p, -1, axis=0) - p, axis=1)  # (n,) from point i to i + 1
    moments = _periodic_moments(p, chord)  # (n, 2) second derivatives at the knots
    knots = np.concatenate([[0.0], np.cumsum(chord)])  # (n + 1,)
    # Arc length of the parameter, from chords of a fine evaluation (1 cm or finer).
    fine = np.concatenate(
        [
            np.linspace(knots[i], knots[i + 1], max(8, int(np.ceil(chord[i] / 0.01))), endpoint=False)
            for i in range(len(p))
        ]
        + [knots[-1:]]
    )
    xy_fine, _, _ = _evaluate(p, chord, moments, knots, fine)
    arc_fine = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xy_fine, axis=0), axis=1))])
    length = float(arc_fine[-1])
    n = max(int(round(length / spacing_m)), 8)
    s = np.linspace(0.0, length, n + 1)
    t = np.interp(s, arc_fine, fine)
    xy, d1, d2 = _evaluate(p, chord, moments, knots, t)
    heading = np.unwrap(np.arctan2(d1[:, 1], d1[:, 0]))
    speed = np.linalg.norm(d1, axis=1)
    curvature = (d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) / speed**3
    xy[-1], curvature[-1] = xy[0], curvature[0]  # the seam: the same point, exactly
    arrays = [s, xy[:, 0].copy(), xy[:, 1].copy(), heading, curvature]
    for a in arrays:
        a.setflags(write=False)
    return SampledPath(*arrays)


def _periodic_moments(p: Array, chord: Array) -> Array:
    """Second derivatives M at the knots of the periodic spline: the cyclic tridiagonal system

    h[i-1] M[i-1] + 2 (h[i-1] + h[i]) M[i] + h[i] M[i+1] = 6 ((p[i+1] - p[i]) / h[i] - (p[i] - p[i-1]) / h[i-1]).
    """
    h_prev = np.roll(chord, 1)
    slope = (np.roll(p, -1, axis=0) - p) / chord[:, None]
    rhs = 6.0 * (slope - np.roll(slope, 1, axis=0))
    return _solve_cyclic_tridiagonal(h_prev, 2.0 * (h_prev + chord), chord, rhs)


def _solve_cyclic_tridiagonal(lower: Array, diag: Array, upper: Array, rhs: Array) -> Array:
    """Solve a[i] x[i-1] + b[i] x[i] + c[i] x[i+1] = r[i] (indices mod n) by Sherman-Morrison and Thomas."""
    n = len(diag)
    gamma = -diag[0]
    b = diag.astype(float).copy()
    b[0] -= gamma
    b[-1] -= lower[0] * upper[-1] / gamma
    u = np.zeros(n)
    u[0], u[-1] = gamma, upper[-1]
    x = _thomas(lower, b, upper, rhs)
    z = _thomas(lower, b, upper, u[:, None])[:, 0]
    v_x = x[0] + lower[0] / gamma * x[-1]  # v = (1, 0, ..., 0, a[0] / gamma)
    v_z = z[0] + lower[0] / gamma * z[-1]
    result: Array = x - np.outer(z, v_x / (1.0 + v_z))
    return result


def _thomas(lower: Array, diag: Array, upper: Array, rhs: Array) -> Array:
    """Solve a plain tridiagonal system (no wrap-around terms), columns of `rhs` at once."""
    n = len(diag)
    c, r = np.zeros(n), np.zeros(rhs.shape)
    c[0], r[0] = upper[0] / diag[0], rhs[0] / diag[0]
    for i in range(1, n):
        m = diag[i] - lower[i] * c[i - 1]
        c[i] = upper[i] / m
        r[i] = (rhs[i] - lower[i] * r[i - 1]) / m
    for i in range(n - 2, -1, -1):
        r[i] -= c[i] * r[i + 1]
    return r


def _evaluate(p: Array, chord: Array, moments: Array, knots: Array, t: Array) -> tuple[Array, Array, Array]:
    """Spline position, first and second derivative at parameters `t` in [0, knots[-1]]; each (len(t), 2)."""
    n = len(p)
    i = np.clip(np.searchsorted(knots, t, side="right") - 1, 0, n - 1)
    j = (i + 1) % n
    h, a = chord[i][:, None], (t - knots[i])[:, None]
    b = h - a
    m0, m1, p0, p1 = moments[i], moments[j], p[i], p[j]
    c0, c1 = p0 / h - m0 * h / 6.0, p1 / h - m1 * h / 6.0
    xy = m0 * b**3 / (6.0 * h) + m1 * a**3 / (6.0 * h) + c0 * b + c1 * a
    d1 = -m0 * b**2 / (2.0 * h) + m1 * a**2 / (2.0 * h) - c0 + c1
    d2 = (m0 * b + m1 * a) / h
    return xy, d1, d2


# ----- geometry on the samples ----------------------------------------------------------


def path_point(path: SampledPath, s: Array) -> tuple[Array, Array, Array, Array, Array, Array]:
    """Centre line at arc lengths `s` (m, any real): x, y, heading (unwrapped), curvature, dx/ds, dy/ds.

    Position is the cubic Hermite curve through the samples and their unit tangents (so
    its direction matches the heading at every sample); heading and curvature are
    interpolated linearly between samples.
    """
    ds = path.spacing_m
    s = np.mod(s, path.length_m)
    u = s / ds
    i = np.clip(np.floor(u).astype(int), 0, path.n - 1)
    t = u - i
    h0, h1 = path.heading_rad[i], path.heading_rad[i + 1]
    t2, t3 = t * t, t * t * t
    w00, w10, w01, w11 = 2 * t3 - 3 * t2 + 1, t3 - 2 * t2 + t, -2 * t3 + 3 * t2, t3 - t2
    v00, v10, v01, v11 = 6 * t2 - 6 * t, 3 * t2 - 4 * t + 1, -6 * t2 + 6 * t, 3 * t2 - 2 * t
    x0, x1, y0, y1 = path.x_m[i], path.x_m[i + 1], path.y_m[i], path.y_m[i + 1]
    cx0, cx1, sy0, sy1 = np.cos(h0) * ds, np.cos(h1) * ds, np.sin(h0) * ds, np.sin(h1) * ds
    x = w00 * x0 + w10 * cx0 + w01 * x1 + w11 * cx1
    y = w00 * y0 + w10 * sy0 + w01 * y1 + w11 * sy1
    dx = (v00 * x0 + v10 * cx0 + v01 * x1 + v11 * cx1) / ds
    dy = (v00 * y0 + v10 * sy0 + v01 * y1 + v11 * sy1) / ds
    heading = h0 + t * (h1 - h0)
    curvature = path.curvature_1pm[i] + t * (path.curvature_1pm[i + 1] - path.curvature_1pm[i])
    return x, y, heading, curvature, dx, dy


def nearest_sample(path: SampledPath, x: Array, y: Array, chunk: int = 4096) -> npt.NDArray[np.int_]:
    """Index of the nearest sample to each point (brute force, in chunks that bound the memory)."""
    px, py = path.x_m[:-1], path.y_m[:-1]
    out = np.empty(x.shape, dtype=int)
    for start in range(0, len(x), chunk):
        sl = slice(start, start + chunk)
        dist2 = (x[sl, None] - px[None]) ** 2 + (y[sl, None] - py[None]) ** 2
        out[sl] = np.argmin(dist2, axis=1)
    return out


def refine_projection(path: SampledPath, x: Array, y: Array, s: Array, iterations: int = 3) -> tuple[Array, Array]:
    """Newton's method from a first guess `s` to the foot point: (p - c(s)) . tangent(s) = 0; returns (s, d).

    Quadratic convergence from a nearest sample (at most about half a spacing off):
    three steps reach rounding error, so centerline(project(p)) gives p back. d is
    read at the last iterate; it is stationary at the foot, so the last step's
    change of s does not move it.
    """
    ds = path.spacing_m
    h_rate = np.diff(path.heading_rad) / ds  # heading change per metre, per interval
    d = np.zeros(x.shape)
    for _ in range(iterations):
        cx, cy, h, _, dcx, dcy = path_point(path, s)
        tx, ty = np.cos(h), np.sin(h)
        rx, ry = x - cx, y - cy
        f = rx * tx + ry * ty
        d = ry * tx - rx * ty
        i = np.minimum((np.mod(s, path.length_m) / ds).astype(int), path.n - 1)
        slope = h_rate[i] * d - (dcx * tx + dcy * ty)
        # Past a centre of curvature the foot is a distance maximum: never step uphill, never far.
        s = s + np.clip(-f / np.minimum(slope, -0.2), -ds, ds)
    return np.mod(s, path.length_m), d


def project_on_path(path: SampledPath, x: Array, y: Array) -> tuple[Array, Array]:
    """(s, d) of points (flat arrays): nearest sample, then Newton onto the interpolated centre line."""
    start = nearest_sample(path, x, y) * path.spacing_m
    return refine_projection(path, x, y, start.astype(float))


def point_at(path: SampledPath, s: float) -> tuple[float, float, float, float, float, float]:
    """`path_point` for one arc length, in floats (the same formulas)."""
    ds, n = path.spacing_m, path.n
    xs, ys, hs, ks = path.lists
    u = (s % path.length_m) / ds
    i = min(int(u), n - 1)
    t = u - i
    h0, h1 = hs[i], hs[i + 1]
    t2 = t * t
    t3 = t2 * t
    w00, w10, w01, w11 = 2 * t3 - 3 * t2 + 1, t3 - 2 * t2 + t, -2 * t3 + 3 * t2, t3 - t2
    v00, v10, v01, v11 = 6 * t2 - 6 * t, 3 * t2 - 4 * t + 1, -6 * t2 + 6 * t, 3 * t2 - 2 * t
    cx0, cx1, sy0, sy1 = math.cos(h0) * ds, math.cos(h1) * ds, math.sin(h0) * ds, math.sin(h1) * ds
    x = w00 * xs[i] + w10 * cx0 + w01 * xs[i + 1] + w11 * cx1
    y = w00 * ys[i] + w10 * sy0 + w01 * ys[i + 1] + w11 * sy1
    dx = (v00 * xs[i] + v10 * cx0 + v01 * xs[i + 1] + v11 * cx1) / ds
    dy = (v00 * ys[i] + v10 * sy0 + v01 * ys[i + 1] + v11 * sy1) / ds
    return x, y, h0 + t * (h1 - h0), ks[i] + t * (ks[i + 1] - ks[i]), dx, dy


def project_point(path: SampledPath, x: float, y: float) -> tuple[float, float]:
    """`project_on_path` for one point, in floats (the nearest sample still found with numpy)."""
    i = int(np.argmin((path.x_m[:-1] - x) ** 2 + (path.y_m[:-1] - y) ** 2))
    ds, length = path.spacing_m, path.length_m
    hs = path.lists[2]
    s, d = i * ds, 0.0
    for _ in range(3):
        cx, cy, h, _, dcx, dcy = point_at(path, s)
        tx, ty = math.cos(h), math.sin(h)
        rx, ry = x - cx, y - cy
        f = rx * tx + ry * ty
        d = ry * tx - rx * ty
        j = min(int((s % length) / ds), path.n - 1)
        slope = (hs[j + 1] - hs[j]) / ds * d - (dcx * tx + dcy * ty)
        s += max(-ds, min(ds, -f / min(slope, -0.2)))
    return s % length, d
