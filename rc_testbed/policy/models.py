"""Registry of the policy networks: `build(config)` returns a fresh network."""

from __future__ import annotations

from rc_testbed.policy.cnn2d import Cnn2d
from rc_testbed.policy.cnn3d import Cnn3d
from rc_testbed.policy.config import ARCHS, PolicyConfig
from rc_testbed.policy.layers import PolicyNetwork
from rc_testbed.policy.lrcn import Lrcn

MODELS: dict[str, type[PolicyNetwork]] = {"cnn2d": Cnn2d, "cnn3d": Cnn3d, "lrcn": Lrcn}
assert tuple(MODELS) == ARCHS


def build(config: PolicyConfig) -> PolicyNetwork:
    """A freshly initialised network for `config` (initialisation follows torch's global RNG)."""
    return MODELS[config.arch](config)


def policy_loss(pred, target):
    """The paper's loss: L2 on steering plus L2 on throttle.

    pred, target: (B, 2) [steering, throttle]. Returns (loss, {"steering": mse, "throttle": mse}).
    """
    err = (pred.float() - target.float()) ** 2  # (B, 2)
    parts = {"steering": err[:, 0].mean(), "throttle": err[:, 1].mean()}
    return parts["steering"] + parts["throttle"], parts
