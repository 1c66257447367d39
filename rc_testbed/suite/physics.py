"""dm_control Physics for the RC-car scenes: its methods are the observation vocabulary."""

from __future__ import annotations

import mujoco
import numpy as np
from dm_control import mujoco as dm_mujoco
from dm_control.mujoco import wrapper

from rc_testbed.world.commands import DriveTrainConfig
from rc_testbed.world.contact_watch import ContactWatch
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
        physics.pending_commands = []
        fleet = physics.fleet
        physics.contact_watch = ContactWatch(model, [h.body_id for h in fleet.handles],
                                             [h.geom_ids for h in fleet.handles], fleet.floor_geom)
        physics._touched = set()
        return physics

    def schedule_command(self, index: int, steering, throttle, apply_at_s: float) -> tuple[float, float]:
        """Validate a command now and apply it once sim time reaches `apply_at_s` (actuation latency).

        Returns the clipped command. Commands take effect at the first physics step
        that starts at or after `apply_at_s`, so latency resolves to the 2 ms step.
        """
        from rc_testbed.world.commands import validate_command

        clipped = validate_command(steering, throttle, car=f"car{index}")
        self.pending_commands.append((apply_at_s, index, clipped))
        self.pending_commands.sort(key=lambda item: item[0])
        return clipped

    def _apply_due_commands(self) -> None:
        now = self.data.time + 1e-9
        while self.pending_commands and self.pending_commands[0][0] <= now:
            _, index, (steering, throttle) = self.pending_commands.pop(0)
            self.fleet.apply(self.data.ptr, index, steering, throttle)

    def step(self, nstep: int = 1) -> None:
        """Advance `nstep` physics steps; contacts made at any of them are kept for `contacts()`."""
        self._touched = set()
        watch = self.contact_watch.in_reach(self.data.ptr, nstep * self.model.opt.timestep)
        if not self.pending_commands and not watch:
            super().step(nstep)
            return
        # Delayed commands fall inside the control step, and a car near another can touch
        # it and bounce clear before the step ends: advance one physics step at a time.
        for _ in range(nstep):
            self._apply_due_commands()
            super().step(1)
            if watch:
                self._touched.update(self.fleet.contacts(self.data.ptr))

    def reset(self, keyframe_id=None) -> None:
        self._touched = set()
        super().reset(keyframe_id)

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
        """Pairs in contact now or at any physics step of the last `step` call.

        (car, car), or (car, -2) for a car touching a non-floor object. Brief touches
        inside a control step count: see world/contact_watch.py.
        """
        return sorted(self._touched.union(self.fleet.contacts(self.data.ptr)))

    def car_qpos(self, index: int) -> np.ndarray:
        h = self.fleet.handles[index]
        return self.data.qpos[h.qpos_adr : h.qpos_adr + 7].copy()
