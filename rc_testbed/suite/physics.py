"""dm_control Physics for the RC-car scenes: its methods are the observation vocabulary."""

from __future__ import annotations

import mujoco
import numpy as np
from dm_control import mujoco as dm_mujoco
from dm_control.mujoco import wrapper

from rc_testbed.world.commands import DriveTrainConfig
from rc_testbed.world.fleet import CarState, Fleet
from rc_testbed.world.track import TrackConfig


class RCPhysics(dm_mujoco.Physics):
    """Physics of a scene of RC cars on a track (or in an arena, which has a track too)."""

    track: TrackConfig
    fleet: Fleet

    @classmethod
    def from_scene(cls, model: mujoco.MjModel, track: TrackConfig) -> "RCPhysics":
        physics = cls.from_model(wrapper.MjModel(model))
        physics.track = track
        physics.fleet = Fleet(physics.model.ptr, track)
        return physics

    @property
    def n_cars(self) -> int:
        return self.fleet.n_cars

    def set_drive_train(self, index: int, drive: DriveTrainConfig) -> None:
        """Per-car command mapping (domain randomisation changes trim and motor gain)."""
        self.fleet.drive[index] = drive

    def apply_command(self, index: int, steering, throttle) -> tuple[float, float]:
        """Validate, clip and apply a normalised command; returns the applied values."""
        return self.fleet.apply(self.data.ptr, index, steering, throttle)

    def car_state(self, index: int) -> CarState:
        return self.fleet.state(self.data.ptr, index)

    def car_states(self) -> list[CarState]:
        return self.fleet.states(self.data.ptr)

    def contacts(self) -> list[tuple[int, int]]:
        """Pairs in contact: (car, car) or (car, -2) for a car touching a non-floor object."""
        return self.fleet.contacts(self.data.ptr)

    def car_qpos(self, index: int) -> np.ndarray:
        h = self.fleet.handles[index]
        return self.data.qpos[h.qpos_adr : h.qpos_adr + 7].copy()
