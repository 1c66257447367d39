"""Pure pursuit steering geometry, as pure functions.

The car is a kinematic bicycle whose reference point is the rear axle. A goal
point at distance L from the rear axle, at lateral offset y in the car's frame
(positive left), lies on the circle through the axle tangent to the heading of
curvature kappa = 2 y / L^2 (Coulter 1992). The bicycle's wheel angle for that
circle is delta = atan(wheelbase * kappa).
"""

from __future__ import annotations

import numpy as np


def rear_axle(x_m: float, y_m: float, yaw_rad: float, rear_offset_m: float) -> tuple[float, float]:
    """World position of the rear axle, `rear_offset_m` behind the chassis origin."""
    return x_m - rear_offset_m * np.cos(yaw_rad), y_m - rear_offset_m * np.sin(yaw_rad)


def to_car_frame(px: float, py: float, x_m: float, y_m: float, yaw_rad: float) -> tuple[float, float]:
    """A world point (m) in the frame of a car at (x, y, yaw): +x forward, +y left."""
    dx, dy = px - x_m, py - y_m
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    return c * dx + s * dy, -s * dx + c * dy


def pursuit_curvature(goal_x_m, goal_y_m):
    """Curvature (1/m, positive left) of the arc from the origin, tangent to +x, through the goal.

    kappa = 2 y / (x^2 + y^2). A goal at the origin gives 0.
    """
    goal_x_m, goal_y_m = np.asarray(goal_x_m, dtype=float), np.asarray(goal_y_m, dtype=float)
    dist2 = goal_x_m**2 + goal_y_m**2
    return np.where(dist2 > 1e-12, 2.0 * goal_y_m / np.maximum(dist2, 1e-12), 0.0)


def curvature_to_steering(curvature_1pm, wheelbase_m: float, max_steer_rad: float):
    """Normalised steering in [-1, 1] for a path curvature (1/m): atan(L kappa) / max_steer."""
    delta = np.arctan(wheelbase_m * np.asarray(curvature_1pm, dtype=float))
    return np.clip(delta / max_steer_rad, -1.0, 1.0)


def lookahead_distance(speed_mps, base_m: float, gain_s: float, min_m: float, max_m: float):
    """Speed-dependent lookahead (m): base + gain * |v|, clipped to [min, max]."""
    return np.clip(base_m + gain_s * np.abs(np.asarray(speed_mps, dtype=float)), min_m, max_m)
