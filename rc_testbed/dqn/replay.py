"""Experience replay: a fixed-capacity ring of transitions in flat numpy arrays."""

from __future__ import annotations

import numpy as np


class ReplayBuffer:
    """Transitions (s, a, r, s', terminal); the oldest are overwritten once full.

    `terminal` is 1 only where the episode truly ended (crash, immobilized); a time
    limit is not terminal, so its s' is still bootstrapped.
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
        self.cursor = 0  # next slot to write
        self.size = 0

    def __len__(self) -> int:
        return self.size

    def add(self, states, actions, rewards, next_states, terminals) -> None:
        """Add a batch of transitions (leading dimension n, or a single one)."""
        states = np.atleast_2d(states)
        n = states.shape[0]
        slots = (self.cursor + np.arange(n)) % self.capacity
        self.states[slots] = states
        self.actions[slots] = np.atleast_1d(actions)
        self.rewards[slots] = np.atleast_1d(rewards)
        self.next_states[slots] = np.atleast_2d(next_states)
        self.terminals[slots] = np.atleast_1d(terminals)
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
        }
