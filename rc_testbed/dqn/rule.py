"""The report's hand rule as a pure function of the compact state (env.state_vector's first entries).

Its own module so that both the baselines and the agent's state (`DQNConfig.rule_feature`,
which shows the agent the rule's choice) can use it without importing each other.
"""

from __future__ import annotations

import numpy as np

from rc_testbed.dqn.actions import LEFT, RIGHT, STRAIGHT


def rule_action(state: np.ndarray, clear_fraction: float = 0.4) -> int:
    """Steer away from the nearest ray: straight while every ray reads > clear_fraction of the range.

    Nearest ray left -> right, right -> left; centre -> towards the freer side.
    """
    left, centre, right = float(state[0]), float(state[1]), float(state[2])
    if min(left, centre, right) > clear_fraction:
        return STRAIGHT
    nearest = int(np.argmin([left, centre, right]))
    if nearest == 0:
        return RIGHT
    if nearest == 2:
        return LEFT
    return LEFT if left >= right else RIGHT
