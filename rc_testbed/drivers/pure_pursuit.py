"""Pure pursuit steering geometry, as pure functions.

The car is a kinematic bicycle whose reference point is the rear axle. A goal
point at distance L from the rear axle, at lateral offset y in the car's frame
(positive left), lies on the circle through the axle tangent to the heading of
curvature kappa = 2 y / L^2 (Coulter 1992). The bicycle's wheel angle for that
circle is delta = atan(wheelbase * kappa).
"""

from __future__ import annotations

import math

# Floats in, floats out: a scripted driver calls these at every control step, where numpy's
# per-call cost on one number was most of the driver's time.


def rear_axle(x_m: float, y_m: float, yaw_rad: float, rear_offset_m: float) -> tuple[float, float]:
    """World position of the rear axle, `rear_offset_m` behind the chassis origin."""
    return x_m - rear_offset_m * math.cos(yaw_rad), y_m - rear_offset_m * math.sin(yaw_rad)


def to_car_frame(px: float, py: float, x_m: float, y_m: float, yaw_rad: float) -> tuple[float, float]:
    """A world point (m) in the frame of a car at (x, y, yaw): +x forward, +y left."""
    dx, dy = px - x_m, py - y_m
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return c * dx + s * dy, -s * dx + c * dy


def pursuit_curvature(goal_x_m: float, goal_y_m: float) -> float:
    """Curvature (1/m, positive left) of the arc from the origin, tangent to +x, through the goal.

    kappa = 2 y / (x^2 + y^2). A goal at the origin gives 0.
    """
    dist2 = goal_x_m * goal_x_m + goal_y_m * goal_y_m
    return 2.0 * goal_y_m / dist2 if dist2 > 1e-12 else 0.0


def curvature_to_steering(curvature_1pm: float, wheelbase_m: float, max_steer_rad: float) -> float:
    """Normalised steering in [-1, 1] for a path curvature (1/m): atan(L kappa) / max_steer."""
    delta = math.atan(wheelbase_m * curvature_1pm)
    return min(1.0, max(-1.0, delta / max_steer_rad))


def lookahead_distance(speed_mps: float, base_m: float, gain_s: float, min_m: float, max_m: float) -> float:
    """Speed-dependent lookahead (m): base + gain * |v|, clipped to [min, max]."""
    return min(max_m, max(min_m, base_m + gain_s * abs(speed_mps)))
