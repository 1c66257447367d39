"""Fast, render-free stepping of `arena/obstacle_avoid` for the DQN agent.

`VecArena` holds several copies of the task, each with its own seed, steps them
one after another with discrete actions and resets finished ones at once (the
returned state of a finished copy is the first state of its next episode; the
episode's last state is in `next_states`). Batching amortises the network's
forward pass over the copies; the physics itself (20 x 2 ms steps per 40 ms
control step) dominates and is the same per frame in a loop or a batch.

The compact state (`state_vector`) is what the report's car saw: its three
distance readings, normalised to [0, 1] by the sensor range, plus its speed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rc_testbed import suite
from rc_testbed.dqn.actions import ActionConfig, action_to_command

STATE_DIM = 4
SPEED_SCALE_MPS = 3.0  # speeds are divided by this (the forward action drives ~2.3 m/s)
DOMAIN, TASK = "arena", "obstacle_avoid"


def state_vector(observation, max_range_m: float) -> np.ndarray:
    """[left, centre, right] / max range and speed / 3 m/s, as float32 (4,)."""
    r = np.asarray(observation["rangefinder"], dtype=np.float64) / max_range_m
    return np.concatenate([r, [observation["speed"][0] / SPEED_SCALE_MPS]]).astype(np.float32)


@dataclass
class EpisodeResult:
    """One finished episode."""

    seed: int | None
    distance_m: float  # forward distance driven (the task's progress)
    steps: int
    status: str
    return_: float


def make_env(random, task_kwargs: dict | None = None):

    return suite.load(DOMAIN, TASK, task_kwargs={**(task_kwargs or {}), "random": random})


class VecArena:
    """n copies of the arena task stepped with discrete actions; finished copies auto-reset."""

    def __init__(self, n_envs: int, seed: int, task_kwargs: dict | None = None, actions: ActionConfig = ActionConfig()):
        if n_envs < 1:
            raise ValueError(f"n_envs must be >= 1, got {n_envs}")
        # Copy i's episode sequence is seeded by (seed, i): reproducible, distinct per copy.
        self.envs = [
            make_env(np.random.SeedSequence([seed, i]).generate_state(1)[0], task_kwargs) for i in range(n_envs)
        ]
        self.actions = actions
        self.max_range_m = self.envs[0].task.config.rangefinder_max_m
        self._returns = np.zeros(n_envs)
        self._steps = np.zeros(n_envs, dtype=int)

    @property
    def n_envs(self) -> int:
        return len(self.envs)

    def reset(self) -> np.ndarray:
        self._returns[:] = 0
        self._steps[:] = 0
        return np.stack([state_vector(env.reset().observation, self.max_range_m) for env in self.envs])

    def step(self, actions):
        """Step every copy. Returns (states, next_states, rewards, terminals, finished).

        next_states (n, 4): the state each action led to (the last one of a finished
        episode); states (n, 4): where each copy is now (a new episode's first state
        after a reset). terminals (n,): 1 for crash/immobilized, 0 otherwise (a time
        limit is not terminal). finished: EpisodeResults of the episodes that ended.
        """
        n = self.n_envs
        states = np.zeros((n, STATE_DIM), dtype=np.float32)
        next_states = np.zeros((n, STATE_DIM), dtype=np.float32)
        rewards = np.zeros(n, dtype=np.float32)
        terminals = np.zeros(n, dtype=np.float32)
        finished: list[EpisodeResult] = []
        for i, (env, action) in enumerate(zip(self.envs, actions)):
            ts = env.step(action_to_command(action, self.actions))
            next_states[i] = state_vector(ts.observation, self.max_range_m)
            rewards[i] = ts.reward
            self._returns[i] += ts.reward
            self._steps[i] += 1
            if ts.last():
                terminals[i] = float(ts.discount == 0.0)
                task = env.task
                finished.append(
                    EpisodeResult(
                        None, float(task.progress_m[0]), int(self._steps[i]), task.status, float(self._returns[i])
                    )
                )
                self._returns[i], self._steps[i] = 0.0, 0
                states[i] = state_vector(env.reset().observation, self.max_range_m)
            else:
                states[i] = next_states[i]
        return states, next_states, rewards, terminals, finished

    def close(self) -> None:
        for env in self.envs:
            env.close()


def run_episode(env, policy, seed: int, actions: ActionConfig = ActionConfig(), on_step=None) -> EpisodeResult:
    """One episode of `policy(state) -> action index` from episode seed `seed` (same seed, same world).

    A policy with `reseed(seed)` (the random baseline) is reseeded first; a policy with
    `actions` (a trained agent) drives with the action set it learnt, not `actions`;
    `on_step(env)`, if given, is called before every step (play uses it to record video frames).
    """
    actions = getattr(policy, "actions", actions)
    if hasattr(policy, "reseed"):
        policy.reseed(int(seed))
    env.task.random.seed(seed)
    max_range = env.task.config.rangefinder_max_m
    ts = env.reset()
    total, steps = 0.0, 0
    while True:
        if on_step is not None:
            on_step(env)
        ts = env.step(action_to_command(policy(state_vector(ts.observation, max_range)), actions))
        total += ts.reward
        steps += 1
        if ts.last():
            return EpisodeResult(seed, float(env.task.progress_m[0]), steps, env.task.status, total)
