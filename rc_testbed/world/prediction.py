"""Where a car will be when a command sent now takes effect: the expert's delay compensation.

A driver that steers from the current state is always one camera-to-wheel delay
late; past about 60 ms the scripted expert weaves out of its lane. So the expert
acts on the state predicted one mean delay ahead (a Smith predictor), rolled out on
the kinematic bicycle with the commands already on their way to the wheels and the
servo's slew limit. Speed is held constant over the horizon (tens of ms). Pure
functions; the simulator supplies the in-flight commands.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

from rc_testbed.world.fleet import CarState
from rc_testbed.world.track import Track
from rc_testbed.world.track_point import pose_coordinates, wrap

PREDICTION_STEP_S = 0.004


def rollout_pose(
    x_m: float,
    y_m: float,
    yaw_rad: float,
    speed_mps: float,
    steer_rad: float,
    target_rad: float,
    schedule: Iterable[tuple[float, float]],
    horizon_s: float,
    wheelbase_m: float,
    slew_rad_s: float,
) -> tuple[float, float, float, float]:
    """(x, y, yaw, yaw rate) of the chassis origin (mid-wheelbase) after `horizon_s`.

    steer_rad: the virtual steering angle now; target_rad: where the servo is heading;
    schedule: [(seconds from now, new target angle)] of commands still in flight.
    Rear-axle kinematic bicycle: the rear axle moves along the heading, yaw rate = v tan(delta) / L.
    """
    half = 0.5 * wheelbase_m
    ax, ay = x_m - half * math.cos(yaw_rad), y_m - half * math.sin(yaw_rad)
    pending = sorted(schedule)
    t, delta, yaw, rate = 0.0, steer_rad, yaw_rad, 0.0
    while t < horizon_s - 1e-12:
        dt = min(PREDICTION_STEP_S, horizon_s - t)
        while pending and pending[0][0] <= t + 1e-12:
            target_rad = pending.pop(0)[1]
        step = slew_rad_s * dt if math.isfinite(slew_rad_s) else math.inf
        delta += max(-step, min(step, target_rad - delta))
        rate = speed_mps * math.tan(delta) / wheelbase_m
        ax += speed_mps * math.cos(yaw) * dt
        ay += speed_mps * math.sin(yaw) * dt
        yaw += rate * dt
        t += dt
    return ax + half * math.cos(yaw), ay + half * math.sin(yaw), yaw, rate


def with_pose(
    track: Track, state: CarState, x_m: float, y_m: float, yaw_rad: float, yaw_rate_rad_s: float | None = None
) -> CarState:
    """`state` moved to a new pose, its track coordinates recomputed."""
    s, d, heading_error, curvature = pose_coordinates(track, x_m, y_m, yaw_rad)
    return CarState(
        index=state.index,
        x_m=float(x_m),
        y_m=float(y_m),
        yaw_rad=wrap(yaw_rad),
        speed_mps=state.speed_mps,
        yaw_rate_rad_s=state.yaw_rate_rad_s if yaw_rate_rad_s is None else float(yaw_rate_rad_s),
        s_m=s,
        lateral_m=d,
        heading_error_rad=heading_error,
        curvature_1pm=curvature,
    )
