"""A thin stateful shell over a compiled scene: apply commands, read car states.

Everything here reads or writes `MjData`; the geometry it uses lives in the
pure modules (track.py, commands.py).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
import numpy.typing as npt

from rc_testbed.world import names
from rc_testbed.world.commands import DriveTrainConfig, command_to_ctrl, validate_command
from rc_testbed.world.scene import CarHandles, car_handles, car_pose, count_cars, forward_speed
from rc_testbed.world.track import Track
from rc_testbed.world.track_point import pose_coordinates

# Half the car's footprint width (tyre outer edges at 0.13 + 0.0225 m).
CAR_HALF_WIDTH_M = 0.15
CAR_HALF_LENGTH_M = 0.24


@dataclass(frozen=True, slots=True)
class CarState:
    """One car's state in world and track coordinates (SI units).

    Slots: a task builds one per car and physical state, and a frozen dataclass with
    slots constructs in half the time of one with a `__dict__`.
    """

    index: int
    x_m: float
    y_m: float
    yaw_rad: float
    speed_mps: float  # along the heading; negative when reversing
    yaw_rate_rad_s: float
    s_m: float  # arc length of the nearest centre-line point
    lateral_m: float  # signed offset from the centre line, positive to the left
    heading_error_rad: float
    curvature_1pm: float  # of the path at this offset (0 on straights)


class Fleet:
    """The cars of one scene: command them and read their states."""

    def __init__(self, model: mujoco.MjModel, track: Track, drive: DriveTrainConfig | None = None) -> None:
        self.model = model
        self.track = track
        self.n_cars = count_cars(model)
        if self.n_cars == 0:
            raise ValueError("model has no cars (no body named 'car0/chassis')")
        self.handles: list[CarHandles] = [car_handles(model, i) for i in range(self.n_cars)]
        self.drive = [drive or DriveTrainConfig() for _ in range(self.n_cars)]
        self.floor_geom = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, names.FLOOR_GEOM)
        owner = np.full(model.ngeom, -1, dtype=int)
        for h in self.handles:
            owner[list(h.geom_ids)] = h.index
        self._geom_owner: list[int] = owner.tolist()  # car index of each geom, -1 for none: plain ints

    def apply(
        self, data: mujoco.MjData, index: int, steering: npt.ArrayLike, throttle: npt.ArrayLike
    ) -> tuple[float, float]:
        """Validate, clip and apply a normalised command to car `index` at once; returns what was applied.

        No delay and an instant servo (the `ideal` vehicle interface); the tasks send
        commands through world/interface.py instead.
        """
        steering, throttle = validate_command(steering, throttle, car=f"car{index}")
        h = self.handles[index]
        ctrl = command_to_ctrl(steering, throttle, self.drive[index])
        # Steering servos integrate their ctrl into the set-point: write the set-point, hold it.
        data.act[list(h.steer_act_adr)] = ctrl[:2]
        data.ctrl[list(h.actuator_ids[:2])] = 0.0
        data.ctrl[list(h.actuator_ids[2:])] = ctrl[2:]
        return steering, throttle

    def state(self, data: mujoco.MjData, index: int) -> CarState:
        h = self.handles[index]
        x, y, yaw = car_pose(data, h)
        a = h.qvel_adr
        # Free-joint velocity: linear in the world frame, angular in the body frame (z is yaw rate on flat ground).
        vx, vy, _, _, _, yaw_rate = data.qvel[a : a + 6].tolist()
        s, d, heading_error, curvature = pose_coordinates(self.track, x, y, yaw)
        return CarState(
            index=index,
            x_m=x,
            y_m=y,
            yaw_rad=yaw,
            speed_mps=forward_speed(vx, vy, yaw),
            yaw_rate_rad_s=yaw_rate,
            s_m=s,
            lateral_m=d,
            heading_error_rad=heading_error,
            curvature_1pm=curvature,
        )

    def states(self, data: mujoco.MjData) -> list[CarState]:
        return [self.state(data, i) for i in range(self.n_cars)]

    def contacts(self, data: mujoco.MjData) -> list[tuple[int, int]]:
        """Pairs (car, other) in contact now; other is another car's index or -2 for a non-floor object."""
        pairs: set[tuple[int, int]] = set()
        ncon = data.ncon
        if not ncon:
            return []
        # One read of each column: every `data.contact.geom1` builds a new view of the buffer.
        contact = data.contact
        owner, floor = self._geom_owner, self.floor_geom
        for g1, g2 in zip(contact.geom1[:ncon].tolist(), contact.geom2[:ncon].tolist()):
            if g1 == floor or g2 == floor:
                continue
            a, b = owner[g1], owner[g2]
            if a >= 0 and b >= 0 and a != b:
                pairs.add((min(a, b), max(a, b)))
            elif a >= 0 and b < 0:
                pairs.add((a, -2))
            elif b >= 0 and a < 0:
                pairs.add((b, -2))
        return sorted(pairs)

    def in_collision(self, data: mujoco.MjData, index: int) -> bool:
        """Whether car `index` touches another car or an obstacle (anything but the floor)."""
        return any(index in pair for pair in self.contacts(data))
