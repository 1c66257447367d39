"""Baseline policies and the comparison the report lacked: distance before a crash, same seeds.

A policy maps the compact state (see env.state_vector) to an action index.
Every policy is scored on the same episode seeds, so each one meets the same
arena layouts, obstacle motions and wandering car.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rc_testbed.dqn.actions import N_ACTIONS, ActionConfig
from rc_testbed.dqn.env import EpisodeResult, make_env, run_episode
from rc_testbed.dqn.rule import rule_action  # noqa: F401  (re-exported: the baselines' rule)


class RandomPolicy:
    """Uniform over the actions; reseeded per episode so runs repeat."""

    def __init__(self, seed: int = 0):
        self.rng = np.random.default_rng(seed)

    def reseed(self, seed: int) -> None:
        self.rng = np.random.default_rng([seed, 1])

    def __call__(self, state) -> int:
        return int(self.rng.integers(N_ACTIONS))


class HeldRule:
    """The hand rule deciding every `every` control steps, holding its action in between, as an agent
    with `action_repeat` does: the rule at the agent's own decision rate."""

    def __init__(self, every: int):
        if every < 1:
            raise ValueError(f"the rule must decide every >= 1 control steps, got {every}")
        self.action_repeat = int(every)

    def __call__(self, state) -> int:
        return rule_action(state)


@dataclass
class Score:
    name: str
    results: list[EpisodeResult]

    @property
    def distances(self) -> np.ndarray:
        return np.array([r.distance_m for r in self.results])

    @property
    def median_m(self) -> float:
        return float(np.median(self.distances))

    @property
    def crash_fraction(self) -> float:
        return float(np.mean([r.status == "crashed" for r in self.results]))


def score_policies(
    policies: dict,
    seeds,
    task_kwargs: dict | None = None,
    time_limit_s: float = 30.0,
    actions: ActionConfig = ActionConfig(),
) -> dict[str, Score]:
    """Run every policy on every episode seed; a crash (or immobilized, or the time limit) ends an episode.

    Distances are the forward distance driven before the episode ended, so an
    episode that reaches the time limit is censored there: report the crash
    fraction next to the median.
    """
    env = make_env(0, {**(task_kwargs or {}), "time_limit_s": time_limit_s, "end_on_crash": True})
    scores = {}
    for name, policy in policies.items():
        results = []
        for seed in seeds:
            results.append(run_episode(env, policy, int(seed), actions))  # an agent brings its own actions
        scores[name] = Score(name, results)
    env.close()
    return scores


def median_distances(policies: dict, seeds, **kwargs) -> dict[str, float]:
    """Median distance driven before a crash (m), per policy name, over the same seeds."""
    return {name: score.median_m for name, score in score_policies(policies, seeds, **kwargs).items()}


def format_scores(scores: dict[str, Score]) -> str:
    lines = [f"{'policy':<10} {'median m':>9} {'mean m':>8} {'p25 m':>7} {'p75 m':>7} {'crashed':>8} {'episodes':>9}"]
    for s in scores.values():
        d = s.distances
        lines.append(
            f"{s.name:<10} {s.median_m:>9.2f} {d.mean():>8.2f} {np.percentile(d, 25):>7.2f} "
            f"{np.percentile(d, 75):>7.2f} {s.crash_fraction:>8.0%} {len(d):>9}"
        )
    return "\n".join(lines)
