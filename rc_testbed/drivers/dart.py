"""DART (Laskey et al. 2017): execute the expert's command plus Gaussian noise, label the clean one."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from rc_testbed.drivers.base import Driver, DriverOutput, clip_unit
from rc_testbed.world.fleet import CarState


class DART:
    """executed = clip(expert label + N(0, std^2)) per channel; label = the expert's clean label; gate True."""

    mode = "dart"

    def __init__(
        self, expert: Driver, noise_std_steering: float = 0.1, noise_std_throttle: float = 0.05, keep_mode: bool = False
    ):
        if noise_std_steering < 0 or noise_std_throttle < 0:
            raise ValueError("noise standard deviations must be >= 0")
        self.expert = expert
        # keep_mode: label frames with what the expert was doing (overtake, lap), not "dart",
        # when the noise rides on every demonstration rather than forming a session kind.
        self.keep_mode = keep_mode
        self.noise_std = np.array([noise_std_steering, noise_std_throttle])
        self.reset(np.random.default_rng(0))

    def reset(self, rng: np.random.Generator) -> None:
        # The expert gets its own stream so its randomness does not shift the noise.
        self.expert.reset(np.random.default_rng(rng.integers(2**63)))
        self._rng = rng

    def act(self, ego: CarState, others: Sequence[CarState] = (), time_s: float = 0.0) -> DriverOutput:
        out = self.expert.act(ego, others, time_s)
        noise = self._rng.normal(0.0, 1.0, 2) * self.noise_std
        return DriverOutput(
            clip_unit(out.label_steering + noise[0]),
            clip_unit(out.label_throttle + noise[1]),
            out.label_steering,
            out.label_throttle,
            out.gate if self.keep_mode else True,
            out.mode if self.keep_mode else self.mode,
            out.phase,
        )
