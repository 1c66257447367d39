"""Policies the deployment loop can drive with: a checkpoint, the scripted expert, a callable.

A deployment policy has `reset()`, `needs_pixels` and `act(observation, physics)
-> (steering, throttle)`. Camera policies read only `observation["fisheye"]`;
the expert reads the simulator state (it is the upper bound, not a camera policy).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from rc_testbed.drivers.overtake import OvertakeDriver
from rc_testbed.world.track import LANES, lane_center_offset


class CheckpointPolicy:
    """A trained behavioural-cloning network driving from its own fisheye."""

    needs_pixels = True

    def __init__(self, driver, name: str):
        self.driver = driver  # a rc_testbed.policy.inference.DrivingPolicy
        self.name = name

    @classmethod
    def from_path(cls, path, device: str = "cpu") -> CheckpointPolicy:
        from rc_testbed.policy.inference import DrivingPolicy  # noqa: PLC0415 - torch only when a network drives

        path = Path(path)
        driver = DrivingPolicy.from_checkpoint(path, device=device)
        return cls(driver, f"{driver.config.arch}:{path.parent.name}/{path.name}")

    def reset(self) -> None:
        self.driver.reset()

    def act(self, observation, physics) -> tuple[float, float]:
        steering, throttle = self.driver.act(observation["fisheye"])
        return float(steering), float(throttle)


class ExpertPolicy:
    """The scripted expert of the task (lane keeper, or the overtaking driver) as a policy."""

    needs_pixels = False
    name = "expert"

    def __init__(self):
        self._driver = None

    def reset(self) -> None:
        self._driver = None

    def act(self, observation, physics) -> tuple[float, float]:
        if self._driver is None:
            self._driver = _expert_for(physics)
        # As in collection: the expert acts on the cars one mean delay ahead (suite/base.py).
        states = physics.predicted_states(physics.car_states(), physics.compensation_horizon_s)
        out = self._driver.act(states[0], states[1:], physics.data.time)
        return out.steering, out.throttle


def _expert_for(physics):

    # The expert keeps the lane the ego started in (the nearest lane centre).
    lateral = physics.car_state(0).lateral_m
    lane = min(LANES, key=lambda lane: abs(lateral - lane_center_offset(physics.track, lane)))
    driver = OvertakeDriver(physics.track, lane)
    driver.reset(np.random.default_rng(0))
    return driver


class CallablePolicy:
    """Wrap `fn(observation, physics) -> (steering, throttle)`."""

    def __init__(self, fn: Callable, needs_pixels: bool = True, name: str = "callable"):
        self.fn, self.needs_pixels, self.name = fn, needs_pixels, name

    def reset(self) -> None:
        pass

    def act(self, observation, physics) -> tuple[float, float]:
        steering, throttle = self.fn(observation, physics)
        return float(steering), float(throttle)


def load_policy(spec: str, device: str = "cpu"):
    """'expert' or the path of a checkpoint written by `rc-testbed train`."""
    if spec == "expert":
        return ExpertPolicy()
    return CheckpointPolicy.from_path(resolve_checkpoint(spec), device=device)


def resolve_checkpoint(spec: str) -> Path:
    """The checkpoint a policy spec names: a file, or a run folder's best.pt (else its checkpoint.pt)."""
    path = Path(spec)
    if path.is_dir():
        candidates = [path / "best.pt", path / "checkpoint.pt"]
        path = next((c for c in candidates if c.exists()), path / "best.pt")
    if not path.exists():
        raise FileNotFoundError(f"policy {spec!r} is neither 'expert' nor an existing checkpoint (looked for {path})")
    return path


def cached_policy(spec: str, device: str = "cpu"):
    """`load_policy`, with the network loaded once per process (worker processes reuse it across jobs).

    The cache is the policy layer's (`policy.inference.cached_driving_policy`, keyed by the
    file's identity, so a retrained RUN/best.pt is loaded again).
    """
    if spec == "expert":
        return ExpertPolicy()
    # Here, not at the top: evaluating the expert needs no torch.
    from rc_testbed.policy.inference import cached_driving_policy  # noqa: PLC0415 - torch only when a network drives

    path = resolve_checkpoint(spec)
    driver = cached_driving_policy(path, device=device)
    return CheckpointPolicy(driver, f"{driver.config.arch}:{path.parent.name}/{path.name}")
