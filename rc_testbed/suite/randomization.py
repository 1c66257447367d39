"""Opt-in domain randomisation, drawn from the episode's random state.

`randomize` is a pure function of the nominal parameters and the rng: it writes
perturbed copies into the model, so episodes never compound perturbations.
"""

from __future__ import annotations

import dataclasses
from dataclasses import asdict, dataclass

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

    def to_dict(self) -> dict:
        return asdict(self)


def randomize(physics, nominal: dict, rng: np.random.RandomState, config: RandomizationConfig) -> dict:
    """Perturb `physics.model` around `nominal`; returns the draws (for logs)."""
    m = physics.model.ptr
    draws = {}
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
        m.cam_pos[cam] += rng.uniform(-1, 1, 3) * config.camera_shift_m
        m.cam_quat[cam] = _pitch(m.cam_quat[cam], rng.uniform(-1, 1) * config.camera_tilt_rad)
        draws[f"car{car}"] = {"mass_scale": scale, "motor_gain": drive.motor_gain, "trim": drive.steering_trim_rad}

    m.light_diffuse[:] = nominal["light_diffuse"] * rng.uniform(*config.light_scale)
    m.mat_rgba[:] = nominal["mat_rgba"]
    floor_material = m.geom_matid[m.geom(names.FLOOR_GEOM).id]
    if floor_material >= 0:
        tint = 1.0 + rng.uniform(-1, 1, 3) * config.floor_tint
        m.mat_rgba[floor_material, :3] = np.clip(nominal["mat_rgba"][floor_material, :3] * tint, 0, 1)
    return draws


def _pitch(quat: np.ndarray, angle: float) -> np.ndarray:
    """Rotate a camera quaternion about its own x axis (tilt up/down)."""
    c, s = np.cos(angle / 2), np.sin(angle / 2)
    w, x, y, z = quat
    # quat * (c, s, 0, 0)
    return np.array([w * c - x * s, w * s + x * c, y * c + z * s, z * c - y * s])
