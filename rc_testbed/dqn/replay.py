"""Experience replay: a fixed-capacity ring of transitions in flat numpy arrays, and n-step windows."""

from __future__ import annotations

from collections import deque

import numpy as np

from rc_testbed.dqn.actions import mirror_actions
from rc_testbed.dqn.env import mirror_states


class ReplayBuffer:
    """Transitions (s, a, r, s', terminal); the oldest are overwritten once full.

    `terminal` is 1 only where the episode truly ended (crash, immobilized); a time
    limit is not terminal, so its s' is still bootstrapped. `steps` is how many
    frames s' lies after s (n-step returns: the target is r + gamma^steps Q(s')).
    """

    def __init__(self, capacity: int, state_dim: int):
        if capacity < 1:
            raise ValueError(f"capacity must be >= 1, got {capacity}")
        self.capacity = capacity
        self.states = np.zeros((capacity, state_dim), dtype=np.float32)
        self.actions = np.zeros(capacity, dtype=np.int64)
        self.rewards = np.zeros(capacity, dtype=np.float32)
        self.next_states = np.zeros((capacity, state_dim), dtype=np.float32)
        self.terminals = np.zeros(capacity, dtype=np.float32)
        self.steps = np.ones(capacity, dtype=np.float32)
        self.cursor = 0  # next slot to write
        self.size = 0

    def __len__(self) -> int:
        return self.size

    def add(self, states, actions, rewards, next_states, terminals, steps=1) -> None:
        """Add a batch of transitions (leading dimension n, or a single one); steps 1 unless n-step."""
        states = np.atleast_2d(states)
        n = states.shape[0]
        slots = (self.cursor + np.arange(n)) % self.capacity
        self.states[slots] = states
        self.actions[slots] = np.atleast_1d(actions)
        self.rewards[slots] = np.atleast_1d(rewards)
        self.next_states[slots] = np.atleast_2d(next_states)
        self.terminals[slots] = np.atleast_1d(terminals)
        self.steps[slots] = np.atleast_1d(steps)
        self.cursor = int((self.cursor + n) % self.capacity)
        self.size = int(min(self.size + n, self.capacity))

    def sample(self, batch_size: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
        """A uniform random mini-batch (with replacement) of the stored transitions."""
        if self.size == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        idx = rng.integers(0, self.size, size=batch_size)
        return {
            "states": self.states[idx],  # (B, state_dim)
            "actions": self.actions[idx],  # (B,)
            "rewards": self.rewards[idx],  # (B,)
            "next_states": self.next_states[idx],  # (B, state_dim)
            "terminals": self.terminals[idx],  # (B,)
            "steps": self.steps[idx],  # (B,)
        }


def discounted_sum(rewards, gamma: float) -> float:
    """sum_j gamma^j r_j over a window of rewards, oldest first."""
    return float(sum(r * gamma**j for j, r in enumerate(rewards)))


class NStepWindows:
    """Turns each copy's 1-step transitions into n-step ones (Sutton 1988; Rainbow uses n = 3).

    A copy's window holds its last n (state, action, reward). A full window gives the
    transition (s_0, a_0, sum gamma^j r_j, s_n, terminal 0, steps n); when the episode
    ends every transition left in the window is flushed with the steps that remain and
    the episode's terminal flag (a time limit still bootstraps from the last state).
    n = 1 passes transitions through unchanged.
    """

    def __init__(self, n_envs: int, n: int, gamma: float):
        if n < 1:
            raise ValueError(f"n_step must be >= 1, got {n}")
        self.n, self.gamma = n, gamma
        self.windows: list[deque] = [deque() for _ in range(n_envs)]

    def add(self, i: int, state, action, reward, next_state, terminal, ended: bool) -> list[tuple]:
        """Record copy i's transition; returns (s, a, R, s', terminal, steps) tuples ready for the buffer."""
        window = self.windows[i]
        window.append((state, action, float(reward)))
        out = []
        if ended:
            while window:
                s, a, _ = window[0]
                out.append(
                    (s, a, discounted_sum([w[2] for w in window], self.gamma), next_state, terminal, len(window))
                )
                window.popleft()
        elif len(window) == self.n:
            s, a, _ = window[0]
            out.append((s, a, discounted_sum([w[2] for w in window], self.gamma), next_state, 0.0, self.n))
            window.popleft()
        return out


def mirror_half(
    batch: dict[str, np.ndarray], rng: np.random.Generator, last_action: bool = False
) -> dict[str, np.ndarray]:
    """The batch with a random half of its transitions mirrored left <-> right (states and actions).

    Rewards, terminals and steps are unchanged by a mirror: the arena's reward (forward
    distance, crash) does not depend on which side an obstacle was passed.
    """
    flip = rng.random(len(batch["actions"])) < 0.5
    out = dict(batch)
    for key in ("states", "next_states"):
        out[key] = np.where(flip[:, None], mirror_states(batch[key], last_action), batch[key])
    out["actions"] = np.where(flip, mirror_actions(batch["actions"]), batch["actions"])
    return out
