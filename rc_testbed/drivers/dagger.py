"""DAgger (Ross et al. 2011): the learner drives, the scripted expert labels the states it visits."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from rc_testbed.drivers.base import Driver, DriverOutput, clip_unit
from rc_testbed.world.fleet import CarState

# A learner maps (ego, others, time_s) to a (steering, throttle) command in [-1, 1].
LearnerAct = Callable[[CarState, Sequence[CarState], float], tuple[float, float]]


def dagger_labels(
    expert: Driver,
    ego_states: Sequence[CarState],
    others_states: Sequence[Sequence[CarState]],
    times_s: Sequence[float],
    seed: int = 0,
) -> np.ndarray:
    """The expert's labels (N, 2) = (steering, throttle) for a trajectory a learner drove.

    The expert is reset with `seed` and fed the states in order, so a stateful
    expert (the overtake driver's phases) follows the learner's trajectory.
    """
    if not len(ego_states) == len(others_states) == len(times_s):
        raise ValueError("ego_states, others_states and times_s must have the same length")
    expert.reset(np.random.default_rng(seed))
    labels = [expert.act(e, o, t).label for e, o, t in zip(ego_states, others_states, times_s)]
    return np.array(labels, dtype=float).reshape(-1, 2)


class DaggerMix:
    """Executes the expert's label with probability beta, else the learner's command; labels are the expert's.

    The learner is asked every step, also when the expert's command is executed,
    so a learner with memory (a frame stack) sees every frame. A learner that
    drives from pixels has `observe(frame)`; the collection loop calls
    `DaggerMix.observe` with the ego's camera frame before each `act`, and it is
    passed on. A learner's `reset()` is called with the expert's.
    """

    mode = "dagger"

    def __init__(self, learner_act: LearnerAct, expert: Driver, beta: float):
        if not 0 <= beta <= 1:
            raise ValueError(f"beta must be in [0, 1], got {beta!r}")
        self.learner_act = learner_act
        self.expert = expert
        self.beta = beta
        self.reset(np.random.default_rng(0))

    def reset(self, rng: np.random.Generator) -> None:
        self.expert.reset(np.random.default_rng(rng.integers(2**63)))
        if hasattr(self.learner_act, "reset"):
            self.learner_act.reset()
        self._rng = rng

    def observe(self, frame) -> None:
        if hasattr(self.learner_act, "observe"):
            self.learner_act.observe(frame)

    def act(self, ego: CarState, others: Sequence[CarState] = (), time_s: float = 0.0) -> DriverOutput:
        out = self.expert.act(ego, others, time_s)
        learner = tuple(clip_unit(u) for u in self.learner_act(ego, others, time_s))
        steering, throttle = out.label if self._rng.random() < self.beta else learner
        return DriverOutput(steering, throttle, out.label_steering, out.label_throttle, True, self.mode, out.phase)
