"""The other car: a lane-keeping leader at a fraction of the expert's speed, or a parked car."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from rc_testbed.drivers.base import DriverOutput
from rc_testbed.drivers.lane_keeper import LaneKeeper, LaneKeeperConfig
from rc_testbed.world.fleet import CarState
from rc_testbed.world.track import Track


class Leader(LaneKeeper):
    """Keeps `lane` at `speed_fraction` of the profile an expert cruising at `reference_speed_mps` drives.

    The whole profile is scaled, corners included, so the leader is slower
    everywhere (the paper's "slightly slower than the overtaking car").
    Gate is True: its lane keeping is a valid demonstration.
    """

    def __init__(
        self,
        track: Track,
        lane: int,
        speed_fraction: float = 0.6,
        reference_speed_mps: float = 6.0,
        config: LaneKeeperConfig = LaneKeeperConfig(),
    ):
        if not 0 < speed_fraction <= 1.0:
            raise ValueError(f"speed_fraction must be in (0, 1], got {speed_fraction!r}")
        super().__init__(track, lane, replace(config, cruise_speed_mps=reference_speed_mps, speed_scale=speed_fraction))
        self.speed_fraction = speed_fraction


class Stationary:
    """Holds throttle 0 (the motors brake to a stop) and steering 0. Never records (gate False)."""

    sees_others = False

    def reset(self, rng: np.random.Generator) -> None:
        pass

    def act(self, ego: CarState, others: Sequence[CarState] = (), time_s: float = 0.0) -> DriverOutput:
        return DriverOutput(0.0, 0.0, 0.0, 0.0, False, "stationary", "parked")
