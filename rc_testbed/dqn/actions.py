"""The discrete action set of the DQN agent, as a pure mapping to RC commands.

The report's car chose between steering options only; reverse is added so the
agent can back out of a crash (the report's recovery) when crashes do not end
the episode.

  | index | name     | steering         | throttle                 |
  |-------|----------|------------------|--------------------------|
  | 0     | left     | +steer (left)    | forward_throttle         |
  | 1     | straight | 0                | forward_throttle         |
  | 2     | right    | -steer (right)   | forward_throttle         |
  | 3     | reverse  | 0                | reverse_throttle (< 0)   |
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

ACTION_NAMES = ("left", "straight", "right", "reverse")
LEFT, STRAIGHT, RIGHT, REVERSE = range(4)
N_ACTIONS = len(ACTION_NAMES)


@dataclass(frozen=True)
class ActionConfig:
    """Commands behind the discrete actions (normalised receiver units, [-1, 1])."""

    forward_throttle: float = 0.35  # about 2.3 m/s (throttle 1 = 6.7 m/s)
    steer: float = 1.0  # full lock: 0.38 rad bicycle angle, ~0.9 m turning radius
    reverse_throttle: float = -0.6  # brakes, then reverses at about 2 m/s

    def __post_init__(self):
        if not 0 < self.forward_throttle <= 1:
            raise ValueError(f"forward_throttle must be in (0, 1], got {self.forward_throttle}")
        if not 0 < self.steer <= 1:
            raise ValueError(f"steer must be in (0, 1], got {self.steer}")
        if not -1 <= self.reverse_throttle < 0:
            raise ValueError(f"reverse_throttle must be in [-1, 0), got {self.reverse_throttle}")

    def to_dict(self) -> dict:
        return asdict(self)


def action_to_command(action: int, config: ActionConfig = ActionConfig()) -> np.ndarray:
    """[steering, throttle] for a discrete action index (raises on an unknown index)."""
    action = int(action)
    if action == LEFT:
        return np.array([config.steer, config.forward_throttle])
    if action == STRAIGHT:
        return np.array([0.0, config.forward_throttle])
    if action == RIGHT:
        return np.array([-config.steer, config.forward_throttle])
    if action == REVERSE:
        return np.array([0.0, config.reverse_throttle])
    raise ValueError(f"action must be in 0..{N_ACTIONS - 1} ({', '.join(ACTION_NAMES)}), got {action}")


def mirror_actions(actions) -> np.ndarray:
    """Action indices seen in a mirror: LEFT and RIGHT swapped, STRAIGHT and REVERSE kept."""
    mirror = np.arange(N_ACTIONS)
    mirror[LEFT], mirror[RIGHT] = RIGHT, LEFT
    return mirror[np.asarray(actions, dtype=np.int64)]
