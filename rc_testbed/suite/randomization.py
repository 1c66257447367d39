"""Opt-in domain randomisation, drawn from the episode's random state.

`randomize` is a pure function of the nominal parameters and the rng: it writes
perturbed copies into the model, so episodes never compound perturbations.

The ranges come in groups that can be asked for alone (`randomization="camera"`,
or a list of groups) or all together (`randomization=True`):

  appearance  light intensity, floor colour
  camera      fisheye mount position and pitch
  dynamics    tyre/floor grip, chassis mass and inertia
  actuators   steering trim, motor gain, the vehicle interface's delay and servo speed

Every draw is made whichever groups are on (a group that is off draws from a
range of width 0), so turning one group on or off never changes another's values.
"""

from __future__ import annotations

import dataclasses
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from rc_testbed.world import names


@dataclass(frozen=True)
class RandomizationConfig:
    """Ranges of each perturbation; a range of (1, 1) or 0 turns that one off."""

    friction_scale: tuple[float, float] = (0.8, 1.15)  # tyre and floor grip
    mass_scale: tuple[float, float] = (0.9, 1.1)  # chassis mass and inertia
    motor_gain: tuple[float, float] = (0.9, 1.05)  # scales the no-load wheel speed
    steering_trim_rad: float = 0.02  # +- uniform, per car
    camera_shift_m: float = 0.01  # +- uniform per axis, fisheye mount
    camera_tilt_rad: float = 0.03  # +- uniform pitch of the fisheye mount
    light_scale: tuple[float, float] = (0.6, 1.2)  # diffuse light intensity
    floor_tint: float = 0.15  # +- per RGB channel on the floor material
    delay_scale: tuple[float, float] = (0.75, 1.5)  # camera-to-wheel delay (every part) of the episode
    servo_slew_scale: tuple[float, float] = (0.7, 1.2)  # servo speed: battery voltage, load, wear

    def __post_init__(self):
        # TOML and JSON give lists; keep the frozen config hashable and comparable.
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, list):
                object.__setattr__(self, f.name, tuple(value))

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def for_groups(cls, groups) -> RandomizationConfig:
        """Default ranges for the named groups (see GROUPS), every other range off."""
        groups = [groups] if isinstance(groups, str) else list(groups)
        unknown = sorted(set(groups) - set(GROUPS))
        if unknown:
            raise ValueError(f"unknown randomisation group(s) {unknown}; groups are {list(GROUPS)} (or true for all)")
        on = {name for group in groups for name in GROUPS[group]}
        return cls(**{name: OFF[name] for name in OFF if name not in on})


GROUPS = {
    "appearance": ("light_scale", "floor_tint"),
    "camera": ("camera_shift_m", "camera_tilt_rad"),
    "dynamics": ("friction_scale", "mass_scale"),
    "actuators": ("steering_trim_rad", "motor_gain", "delay_scale", "servo_slew_scale"),
}
# The value of each range that perturbs nothing.
OFF: dict[str, Any] = {
    "friction_scale": (1.0, 1.0),
    "mass_scale": (1.0, 1.0),
    "motor_gain": (1.0, 1.0),
    "steering_trim_rad": 0.0,
    "camera_shift_m": 0.0,
    "camera_tilt_rad": 0.0,
    "light_scale": (1.0, 1.0),
    "floor_tint": 0.0,
    "delay_scale": (1.0, 1.0),
    "servo_slew_scale": (1.0, 1.0),
}


def randomize(physics, nominal: dict, rng: np.random.RandomState, config: RandomizationConfig) -> dict:
    """Perturb `physics.model` around `nominal`; returns the draws (for logs)."""
    m = physics.model.ptr
    draws: dict[str, Any] = {}
    friction = rng.uniform(*config.friction_scale)
    m.geom_friction[:] = nominal["geom_friction"]
    m.geom_friction[:, 0] *= friction
    draws["friction_scale"] = friction

    m.body_mass[:] = nominal["body_mass"]
    m.body_inertia[:] = nominal["body_inertia"]
    m.cam_pos[:] = nominal["cam_pos"]
    m.cam_quat[:] = nominal["cam_quat"]
    for car, handles in enumerate(physics.fleet.handles):
        scale = rng.uniform(*config.mass_scale)
        m.body_mass[handles.body_id] *= scale
        m.body_inertia[handles.body_id] *= scale
        drive = dataclasses.replace(
            nominal["drive"][car],
            motor_gain=rng.uniform(*config.motor_gain),
            steering_trim_rad=rng.uniform(-1, 1) * config.steering_trim_rad,
        )
        physics.set_drive_train(car, drive)
        cam = m.camera(handles.fisheye_camera).id
        shift = rng.uniform(-1, 1, 3) * config.camera_shift_m
        tilt = rng.uniform(-1, 1) * config.camera_tilt_rad
        m.cam_pos[cam] += shift
        m.cam_quat[cam] = _pitch(m.cam_quat[cam], tilt)
        draws[f"car{car}"] = {
            "mass_scale": scale,
            "motor_gain": drive.motor_gain,
            "trim": drive.steering_trim_rad,
            "camera_shift_m": shift.tolist(),
            "camera_tilt_rad": tilt,
        }

    light = rng.uniform(*config.light_scale)
    m.light_diffuse[:] = nominal["light_diffuse"] * light
    draws["light_scale"] = light
    m.mat_rgba[:] = nominal["mat_rgba"]
    floor_material = m.geom_matid[m.geom(names.FLOOR_GEOM).id]
    if floor_material >= 0:
        tint = 1.0 + rng.uniform(-1, 1, 3) * config.floor_tint
        m.mat_rgba[floor_material, :3] = np.clip(nominal["mat_rgba"][floor_material, :3] * tint, 0, 1)
        draws["floor_tint_factor"] = tint.tolist()
    # The vehicle interface's scales, drawn after the model's (whose values are those of v0).
    draws["delay_scale"] = rng.uniform(*config.delay_scale)
    draws["servo_slew_scale"] = rng.uniform(*config.servo_slew_scale)
    return draws


def _pitch(quat: np.ndarray, angle: float) -> np.ndarray:
    """Rotate a camera quaternion about its own x axis (tilt up/down)."""
    c, s = np.cos(angle / 2), np.sin(angle / 2)
    w, x, y, z = quat
    # quat * (c, s, 0, 0)
    return np.array([w * c - x * s, w * s + x * c, y * c + z * s, z * c - y * s])
