"""Toy environments for the vector-env tests: importable by name, so spawned workers can build them."""

from __future__ import annotations

import gymnasium
import numpy as np


class InfoToyEnv(gymnasium.Env):
    """Counts its steps; every reset and step returns `info`; the episode ends at step `ends_at`."""

    def __init__(self, info: dict, ends_at: int = 3):
        self.observation_space = gymnasium.spaces.Box(-np.inf, np.inf, (1,), np.float32)
        self.action_space = gymnasium.spaces.Box(-1.0, 1.0, (2,), np.float32)
        self._info, self._ends_at, self._t = info, ends_at, 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self._t = 0
        return np.array([0.0], np.float32), dict(self._info)

    def step(self, action):
        self._t += 1
        return np.array([self._t], np.float32), float(self._t), self._t == self._ends_at, False, dict(self._info)
