"""Recovery injection, the paper's Algorithm 1: oscillate out of the lane, record only the return.

The driver cycles through three phases:
  drive      normal lane keeping for a random time; not recorded.
  swerve_out the executed command steers away from the lane centre along a cosine
             path to an offset drawn from the small or the large range (random side,
             flipped where it would leave the track by more than `max_offtrack_m`);
             ends once |e| reaches the amplitude. NEVER recorded.
  return     the expert's clean command is executed (executed == label) and the car
             comes back; ends when |e| < `settle_offset_m` or on a timeout.

Gate rule (the record button), with e = lateral - lane_centre (m) on this tick and
e_prev on the previous tick:

  gate = (phase == "return") and |e| > min_gate_offset_m and e * (e - e_prev) < 0

The last term is e * de/dt < 0 with de/dt as the backward difference over one
tick: it holds only while the offset shrinks, and it implies |e| < |e_prev|, so an
overshoot past the centre (|e| growing on the other side) is never recorded.
Labels are always the lane keeper's clean command for the current state.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np

from rc_testbed.drivers.base import DriverOutput, clip_unit
from rc_testbed.drivers.lane_keeper import LaneKeeper
from rc_testbed.drivers.reference import LaneChange, change_length_m
from rc_testbed.world.fleet import CarState

SMALL, LARGE = "small", "large"


@dataclass(frozen=True)
class RecoveryConfig:
    """Timing and sizes of the oscillations (SI units)."""

    drive_time_s: tuple[float, float] = (1.0, 2.5)  # uniform, between swerves
    small_offset_m: tuple[float, float] = (0.2, 0.4)  # uniform swerve amplitude, small ones
    large_offset_m: tuple[float, float] = (0.5, 0.8)  # and large ones
    large_probability: float = 0.5
    swerve_duration_s: float = 0.6  # the swerve path's length is speed * this
    swerve_min_length_m: float = 1.5
    swerve_overshoot_m: float = 0.1  # aim past the amplitude so the car does reach it
    swerve_timeout_s: float = 3.0
    return_timeout_s: float = 4.0
    settle_offset_m: float = 0.05
    min_gate_offset_m: float = 0.05  # closer than this to the centre is lane keeping, not recovery
    max_offtrack_m: float = 0.0  # how far past the track edge a swerve may aim (0: centre stays on it)

    def __post_init__(self):
        for name in ("drive_time_s", "small_offset_m", "large_offset_m"):
            lo, hi = getattr(self, name)
            if not 0 <= lo <= hi:
                raise ValueError(f"RecoveryConfig.{name} must be an ordered pair >= 0, got {(lo, hi)!r}")
        if not 0 <= self.large_probability <= 1:
            raise ValueError("large_probability must be in [0, 1]")

    def to_dict(self) -> dict:
        return asdict(self)


def recovery_gate(phase: str, offset_m: float, previous_offset_m: float | None, min_offset_m: float) -> bool:
    """The record button: returning, off-centre by more than `min_offset_m`, and the offset shrinking."""
    if phase != "return" or previous_offset_m is None:
        return False
    return bool(abs(offset_m) > min_offset_m and offset_m * (offset_m - previous_offset_m) < 0)


@dataclass(frozen=True)
class Swerve:
    """One excursion, for logs: when it started, its size class, target amplitude and side (+1 left)."""

    time_s: float
    size: str
    amplitude_m: float
    side: int


class OscillatingRecovery:
    """Wraps a lane keeper with deliberate out-of-lane swerves; records only the returns."""

    mode = "recovery"

    def __init__(self, expert: LaneKeeper, config: RecoveryConfig = RecoveryConfig()):
        self.expert = expert
        self.config = config
        self.reset(np.random.default_rng(0))

    def reset(self, rng: np.random.Generator) -> None:
        self._rng = rng
        self.expert.reset(rng)
        self.phase = "drive"
        self.swerves: list[Swerve] = []
        self._phase_until_s: float | None = None
        self._path: LaneChange | None = None
        self._previous_offset_m: float | None = None

    def _start_swerve(self, ego: CarState, time_s: float) -> None:
        c, rng, track = self.config, self._rng, self.expert.track
        size = LARGE if rng.random() < c.large_probability else SMALL
        amplitude = float(rng.uniform(*(c.large_offset_m if size == LARGE else c.small_offset_m)))
        side = 1 if rng.random() < 0.5 else -1
        centre = self.expert.lane_offset_m
        if abs(centre + side * amplitude) > track.half_width_m + c.max_offtrack_m:
            side = -side
        length = change_length_m(ego.speed_mps, c.swerve_duration_s, c.swerve_min_length_m)
        self._path = LaneChange(ego.s_m, length, centre, centre + side * (amplitude + c.swerve_overshoot_m))
        self.swerves.append(Swerve(time_s, size, amplitude, side))
        self.phase, self._phase_until_s = "swerve_out", time_s + c.swerve_timeout_s

    def _update_phase(self, ego: CarState, offset_m: float, time_s: float) -> None:
        c = self.config
        if self._phase_until_s is None:
            self._phase_until_s = time_s + self._rng.uniform(*c.drive_time_s)
        if self.phase == "drive" and time_s >= self._phase_until_s:
            self._start_swerve(ego, time_s)
        elif self.phase == "swerve_out":
            if abs(offset_m) >= self.swerves[-1].amplitude_m or time_s >= self._phase_until_s:
                self.phase, self._phase_until_s = "return", time_s + c.return_timeout_s
        elif self.phase == "return":
            if abs(offset_m) < c.settle_offset_m or time_s >= self._phase_until_s:
                self.phase = "drive"
                self._phase_until_s = time_s + self._rng.uniform(*c.drive_time_s)

    def act(self, ego: CarState, others: Sequence[CarState] = (), time_s: float = 0.0) -> DriverOutput:
        offset = ego.lateral_m - self.expert.lane_offset_m
        self._update_phase(ego, offset, time_s)
        label_steering, label_throttle = (clip_unit(u) for u in self.expert.command(ego))
        steering = label_steering
        if self.phase == "swerve_out":
            path, track = self._path, self.expert.track
            assert path is not None  # set by _start_swerve on entering swerve_out
            steering = clip_unit(self.expert.steering(ego, lambda s: float(path.offset(track, s))))
        gate = recovery_gate(self.phase, offset, self._previous_offset_m, self.config.min_gate_offset_m)
        self._previous_offset_m = offset
        return DriverOutput(steering, label_throttle, label_steering, label_throttle, gate, self.mode, self.phase)
