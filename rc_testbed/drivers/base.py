"""What every scripted driver returns, and the protocol it follows.

A driver sees its own car's state and the other cars' states (track-frame
`CarState`s from `world.fleet`) and returns one `DriverOutput` per control
tick (25 Hz). Drivers are seeded only through the `rng` given to `reset`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from rc_testbed.world.fleet import CarState

MODES = ("lap", "recovery", "overtake", "follow", "dart", "dagger", "stationary")


@dataclass(frozen=True)
class DriverOutput:
    """One tick of a driver.

    steering, throttle              the EXECUTED command, normalised to [-1, 1]
    label_steering, label_throttle  the expert's clean intended command in [-1, 1]
                                    (the training label)
    gate                            the record button: this frame is a training label
    mode                            one of `MODES` (what kind of driving this is)
    phase                           the driver's internal phase, for logs
    """

    steering: float
    throttle: float
    label_steering: float
    label_throttle: float
    gate: bool
    mode: str
    phase: str

    def __post_init__(self):
        for name in ("steering", "throttle", "label_steering", "label_throttle"):
            value = getattr(self, name)
            if not (math.isfinite(value) and -1.0 <= value <= 1.0):
                raise ValueError(f"DriverOutput.{name} must be finite and in [-1, 1], got {value!r}")
        if self.mode not in MODES:
            raise ValueError(f"DriverOutput.mode must be one of {MODES}, got {self.mode!r}")

    @property
    def command(self) -> tuple[float, float]:
        """(steering, throttle) to execute."""
        return self.steering, self.throttle

    @property
    def label(self) -> tuple[float, float]:
        """(label_steering, label_throttle), the training target."""
        return self.label_steering, self.label_throttle


class Driver(Protocol):
    """A scripted driver for one car; works for any car on the track it was built for.

    A driver whose commands never depend on the other cars may say so with a class
    attribute `sees_others = False`: a task then passes it no other cars, and spares
    their prediction. Without it a driver sees every car.
    """

    def reset(self, rng: np.random.Generator) -> None:
        """Start a new episode; all randomness comes from `rng`."""

    def act(self, ego: CarState, others: Sequence[CarState], time_s: float) -> DriverOutput:
        """The command for this tick (time_s: episode time in seconds)."""


def clip_unit(value: float) -> float:
    """Clip to [-1, 1] as a plain float."""
    return float(min(1.0, max(-1.0, value)))


def clean_output(steering: float, throttle: float, mode: str, phase: str, gate: bool = True) -> DriverOutput:
    """An output whose executed command is the expert's own clean command."""
    steering, throttle = clip_unit(steering), clip_unit(throttle)
    return DriverOutput(steering, throttle, steering, throttle, gate, mode, phase)
