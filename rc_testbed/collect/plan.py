"""Session plans: which kind of driving each episode of a collection records.

A plan is a list of weighted `PlanItem`s; episode `i` of a collection gets the
item chosen by `item_for_episode(plan, i)`, a deterministic interleaving that
keeps the recorded composition close to the weights at any episode count (so a
small demo dataset has the same mix as a large one).

The `paper` plan mirrors the OP-CAS paper's data: half of it is
overtaking demonstrations (a stationary car on straights and in corners, then a
moving car slightly slower than the overtaking one), a quarter is recovery
("lane-keep assist") driving, the rest normal laps. Solo and two-car sessions
are separate items.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np


@dataclass(frozen=True)
class PlanItem:
    """One kind of episode.

    kind: "laps" (lane keeping), "recovery" (oscillating return-to-lane), "dart"
    (noisy laps), "overtake" (pass another car while lapping).
    task: the suite task it runs on; other: how the second car behaves
    ("none", "stationary", "slower").
    """

    name: str
    kind: str
    task: str
    weight: float
    other: str = "none"

    def to_dict(self) -> dict:
        return asdict(self)


PLANS: dict[str, tuple[PlanItem, ...]] = {
    # Weights are per episode, chosen so the *recorded* (gated) frames split as the
    # paper's data: overtaking sessions 1/2, recovery 1/4, laps 1/4. A two-car
    # session records twice the frames; recovery keeps only ~24 % of its frames
    # (the return-to-lane parts), so it needs about 4x the episodes.
    "paper": (
        PlanItem("overtake_stationary_straight", "overtake", "overtake_straight", 0.5, "stationary"),
        PlanItem("overtake_stationary_corner", "overtake", "overtake_corner", 0.5, "stationary"),
        PlanItem("overtake_slower_straight", "overtake", "overtake_straight_moving", 0.25, "slower"),
        PlanItem("overtake_slower_corner", "overtake", "overtake_corner_moving", 0.25, "slower"),
        PlanItem("recovery_solo", "recovery", "lane_keep", 4.0),
        PlanItem("laps_solo", "laps", "lane_keep", 1.0),
    ),
    "laps": (PlanItem("laps_solo", "laps", "lane_keep", 1.0),),
    "recovery": (PlanItem("recovery_solo", "recovery", "lane_keep", 1.0),),
    "overtake": (
        PlanItem("overtake_stationary_straight", "overtake", "overtake_straight", 0.25, "stationary"),
        PlanItem("overtake_stationary_corner", "overtake", "overtake_corner", 0.25, "stationary"),
        PlanItem("overtake_slower_straight", "overtake", "overtake_straight_moving", 0.25, "slower"),
        PlanItem("overtake_slower_corner", "overtake", "overtake_corner_moving", 0.25, "slower"),
    ),
    # One place at a time: e.g. a DAgger round aimed at the case a policy fails.
    "overtake_corner": (
        PlanItem("overtake_stationary_corner", "overtake", "overtake_corner", 0.5, "stationary"),
        PlanItem("overtake_slower_corner", "overtake", "overtake_corner_moving", 0.5, "slower"),
    ),
    "overtake_straight": (
        PlanItem("overtake_stationary_straight", "overtake", "overtake_straight", 0.5, "stationary"),
        PlanItem("overtake_slower_straight", "overtake", "overtake_straight_moving", 0.5, "slower"),
    ),
    "dart": (
        PlanItem("dart_solo", "dart", "lane_keep", 0.5),
        PlanItem("overtake_stationary_straight", "overtake", "overtake_straight", 0.25, "stationary"),
        PlanItem("overtake_stationary_corner", "overtake", "overtake_corner", 0.25, "stationary"),
    ),
    # The paper's pipeline without its recovery data: the ablation of issue 7.
    "no_recovery": (
        PlanItem("overtake_stationary_straight", "overtake", "overtake_straight", 0.5, "stationary"),
        PlanItem("overtake_stationary_corner", "overtake", "overtake_corner", 0.5, "stationary"),
        PlanItem("overtake_slower_straight", "overtake", "overtake_straight_moving", 0.25, "slower"),
        PlanItem("overtake_slower_corner", "overtake", "overtake_corner_moving", 0.25, "slower"),
        PlanItem("laps_solo", "laps", "lane_keep", 2.0),
    ),
}


def get_plan(name: str) -> tuple[PlanItem, ...]:
    if name not in PLANS:
        raise ValueError(f"unknown plan {name!r}; plans are {sorted(PLANS)}")
    return PLANS[name]


def item_for_episode(plan: tuple[PlanItem, ...], index: int) -> PlanItem:
    """The item of episode `index`: largest-deficit-first interleaving of the weights."""
    return plan[schedule(plan, index + 1)[index]]


def schedule(plan: tuple[PlanItem, ...], n_episodes: int) -> list[int]:
    """Item indices for episodes 0..n-1; every prefix tracks the weights as closely as whole episodes allow."""
    weights = np.array([item.weight for item in plan], dtype=float)
    weights = weights / weights.sum()
    counts = np.zeros(len(plan))
    order = []
    for episode in range(n_episodes):
        deficit = weights * (episode + 1) - counts
        choice = int(np.argmax(deficit))  # ties go to the earlier item
        counts[choice] += 1
        order.append(choice)
    return order
