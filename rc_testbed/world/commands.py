"""Normalised RC commands to actuator controls, as pure functions.

Each car takes `steering` and `throttle` in [-1, 1], the unit-free receiver PWM
of the paper. The mapping, as documented in the README:

  steering  s in [-1, 1] -> virtual (bicycle) wheel angle delta = s * max_steer_rad
            (+ trim), positive to the left; the two front wheels get the inner and
            outer Ackermann angles, tan(inner) = L tan(delta) / (L - W/2 tan(delta)).
  throttle  t >= 0 -> commanded wheel speed t * max_wheel_speed_rad_s (the motor's
            no-load speed, scaled by motor_gain). The torque-limited velocity
            actuators then behave as a DC motor: full torque from standstill,
            falling to zero at the commanded speed.
            t < 0 -> commanded speed t * reverse_fraction * max speed: while the car
            still rolls forward this brakes with up to the stall torque, then it
            reverses, as an RC speed controller's brake-then-reverse does.

Values outside [-1, 1] are clipped; NaN or infinite values raise `CommandError`
naming the car and the field.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import numpy.typing as npt


class CommandError(ValueError):
    """A command that cannot be applied (NaN, infinite or wrongly shaped)."""


@dataclass(frozen=True)
class DriveTrainConfig:
    """Constants of the command mapping; see assets/rc_car/README.md for sources."""

    wheelbase_m: float = 0.33
    track_width_m: float = 0.26
    wheel_radius_m: float = 0.055
    max_steer_rad: float = 0.38  # virtual bicycle angle at full lock (inner wheel ~0.44 rad)
    max_wheel_speed_rad_s: float = 125.0  # no-load speed at full throttle: 6.9 m/s at the tyre
    reverse_fraction: float = 0.5  # reverse is slower than forward, as on RC speed controllers
    steering_trim_rad: float = 0.0  # mechanical trim (domain randomisation sets it)
    motor_gain: float = 1.0  # scales the no-load speed (domain randomisation sets it)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def validate_command(steering: npt.ArrayLike, throttle: npt.ArrayLike, car: str = "car") -> tuple[float, float]:
    """Clip a command to [-1, 1]; raise CommandError on NaN/inf or non-scalars."""
    return _valid_scalar(steering, "steering", car), _valid_scalar(throttle, "throttle", car)


def _valid_scalar(value: npt.ArrayLike, field: str, car: str) -> float:
    # A float (numpy's float64 is one) needs no array: every car's command passes here each step.
    if isinstance(value, float):
        scalar = float(value)
    else:
        array = np.asarray(value, dtype=float)
        if array.shape not in ((), (1,)):
            raise CommandError(f"{car}: {field} must be a scalar, got shape {array.shape}")
        scalar = float(array.reshape(()))
    if not math.isfinite(scalar):
        raise CommandError(f"{car}: {field} is {scalar!r}; commands must be finite numbers in [-1, 1]")
    return min(1.0, max(-1.0, scalar))


def ackermann_angles(delta_rad: float, wheelbase_m: float, track_width_m: float) -> tuple[float, float]:
    """(left, right) front wheel angles (rad) for a virtual bicycle angle `delta_rad`.

    Both wheels' axles then meet the rear axle's line at one point, so neither
    tyre scrubs at low speed: cot(outer) - cot(inner) = W / L.
    """
    t = math.tan(delta_rad)
    left = math.atan(wheelbase_m * t / (wheelbase_m - 0.5 * track_width_m * t))
    right = math.atan(wheelbase_m * t / (wheelbase_m + 0.5 * track_width_m * t))
    return left, right


def wheel_speed_rad_s(throttle: float, config: DriveTrainConfig) -> float:
    """Commanded wheel speed of a validated throttle: forward at full scale, reverse slower."""
    scale = 1.0 if throttle >= 0 else config.reverse_fraction
    return throttle * scale * config.max_wheel_speed_rad_s * config.motor_gain


def command_to_ctrl(steering: float, throttle: float, config: DriveTrainConfig) -> np.ndarray:
    """Actuator controls, in the car's actuator order (see names.CAR_ACTUATORS).

    Inputs are assumed validated (see `validate_command`).
    """
    delta = steering * config.max_steer_rad + config.steering_trim_rad
    left, right = ackermann_angles(delta, config.wheelbase_m, config.track_width_m)
    wheel_speed = wheel_speed_rad_s(throttle, config)
    return np.array([left, right, wheel_speed, wheel_speed, wheel_speed, wheel_speed])


def turning_radius_m(steering: float, config: DriveTrainConfig) -> float:
    """Kinematic (no-slip) radius of the rear axle's centre at a steering command."""
    delta = steering * config.max_steer_rad + config.steering_trim_rad
    if abs(np.tan(delta)) < 1e-12:
        return float("inf")
    return float(config.wheelbase_m / abs(np.tan(delta)))
