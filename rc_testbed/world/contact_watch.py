"""Which control steps need their contacts checked at every physics step.

A control step (40 ms) spans 20 physics steps. A car that clips another car or an
obstacle can touch it and bounce clear inside that window, so contacts read only at
the end of the control step miss the collision (seen in closed-loop trials: a car
that knocked the stationary car over scored as "time_up", not "crashed"). Checking
every physics step costs about a third of the physics time, so it is done only when
a car is within reach of something it could touch before the control step ends.

Reach is a bounding-volume test: each car is a sphere about its chassis body that
holds all of its geoms; an obstacle box (a wall) is its own oriented box, any other
colliding geom its bounding sphere (`geom_rbound`; planes and other unbounded geoms
are always in reach); the gap between a car and an obstacle must exceed what a
closing speed of `max_closing_speed_mps` covers in the step's duration. (Boxes are
not spheres because an arena wall's bounding sphere holds most of the arena.)
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

import mujoco
import numpy as np

# Two cars at their ~8 m/s top speed head-on close at 16 m/s: 0.64 m per control step.
MAX_CLOSING_SPEED_MPS = 16.0


def car_bounding_radius(model: mujoco.MjModel, body_id: int, geom_ids: Iterable[int]) -> float:
    """Radius (m) about body `body_id`'s origin of a sphere holding the geoms `geom_ids`, at qpos0."""
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    centre = data.xpos[body_id]
    ids = np.fromiter(geom_ids, dtype=int)
    reach = np.linalg.norm(data.geom_xpos[ids] - centre, axis=1) + model.geom_rbound[ids]
    return float(reach.max())


def colliding_geoms(model: mujoco.MjModel, exclude: Iterable[int]) -> np.ndarray:
    """Ids of the geoms that can collide with something (contype or conaffinity set), minus `exclude`."""
    can_collide = (model.geom_contype != 0) | (model.geom_conaffinity != 0)
    ids = np.flatnonzero(can_collide)
    return np.setdiff1d(ids, np.fromiter(exclude, dtype=int))


class ContactWatch:
    """Says whether any car may touch another car or an obstacle within the next `duration_s`."""

    def __init__(
        self,
        model: mujoco.MjModel,
        car_bodies: Sequence[int],
        car_geoms: Sequence[Iterable[int]],
        floor_geom: int,
        max_closing_speed_mps: float = MAX_CLOSING_SPEED_MPS,
    ) -> None:
        self.car_bodies = np.asarray(car_bodies, dtype=int)
        self.car_radii = np.array([car_bounding_radius(model, b, g) for b, g in zip(car_bodies, car_geoms)])
        self._car_bodies, self._car_radii = self.car_bodies.tolist(), self.car_radii.tolist()
        owned = set().union(*car_geoms) | {floor_geom}
        obstacles = colliding_geoms(model, owned)
        is_box = model.geom_type[obstacles] == mujoco.mjtGeom.mjGEOM_BOX
        self.boxes = obstacles[is_box]
        self.box_half_sizes = model.geom_size[self.boxes].copy()
        self.obstacles = obstacles[~is_box]  # bounded by spheres
        self.obstacle_radii = model.geom_rbound[self.obstacles].copy()
        unbounded = (model.geom_type[self.obstacles] == mujoco.mjtGeom.mjGEOM_PLANE) | (self.obstacle_radii <= 0)
        self.always = bool(unbounded.any())
        self.max_closing_speed_mps = max_closing_speed_mps

    def in_reach(self, data: mujoco.MjData, duration_s: float) -> bool:
        if self.always:
            return True
        reach = self.max_closing_speed_mps * duration_s
        # Car pairs in floats (a handful of cars; numpy's broadcasting cost more than the test).
        xpos = data.xpos
        centres = [xpos[body].tolist() for body in self._car_bodies]
        radii = self._car_radii
        for i in range(len(centres)):
            for j in range(i + 1, len(centres)):
                if math.dist(centres[i], centres[j]) - radii[i] - radii[j] < reach:
                    return True
        if not (len(self.obstacles) or len(self.boxes)):
            return False
        cars = np.array(centres)
        if len(self.obstacles):
            gaps = np.linalg.norm(cars[:, None] - data.geom_xpos[self.obstacles][None], axis=-1)
            gaps -= self.car_radii[:, None] + self.obstacle_radii[None]
            if (gaps < reach).any():
                return True
        if len(self.boxes):
            gaps = (
                box_distances(
                    cars, data.geom_xpos[self.boxes], data.geom_xmat[self.boxes].reshape(-1, 3, 3), self.box_half_sizes
                )
                - self.car_radii[:, None]
            )
            if (gaps < reach).any():
                return True
        return False


def box_distances(points: np.ndarray, centres: np.ndarray, rotations: np.ndarray, half_sizes: np.ndarray) -> np.ndarray:
    """(P, B) distances (m) from points (P, 3) to oriented boxes (B: centre, world-from-box rotation, half sizes); 0 inside."""
    local = np.einsum("pbj,bjk->pbk", points[:, None] - centres[None], rotations)  # R^T (p - c) for each box
    outside = np.maximum(np.abs(local) - half_sizes[None], 0.0)
    distances: np.ndarray = np.linalg.norm(outside, axis=-1)
    return distances
