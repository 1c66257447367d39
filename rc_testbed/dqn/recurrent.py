"""A recurrent Q-network and the episode replay it trains from (DRQN, Hausknecht and Stone 2015;
sequences with a burn-in as in R2D2, Kapturowski et al. 2019).

Three rays see an obstacle only while it crosses one of them; a memory of what left the
rays is what a feed-forward agent on the last few readings lacks. `RecurrentQNetwork`
reads one state per decision and carries a GRU state between decisions; it starts each
episode from zeros.

Training samples windows of stored episodes: `burn_in` decisions that only warm the GRU
up (no loss on them) and then `sequence_length` decisions with the usual n-step double-DQN
loss, both networks run over the whole window from a zero state. n-step returns are
computed once, when an episode is stored (`nstep_fields`), with the same rule as
`replay.NStepWindows`: a window that reaches the episode's end takes the steps that remain
and bootstraps from the last state unless the episode ended in a terminal state.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn


class RecurrentQNetwork(nn.Module):
    """state -> dense(hidden[0]) -> GRU(recurrent) -> dense(hidden[1:]) -> one value per action."""

    def __init__(self, state_dim: int, n_actions: int, hidden: tuple[int, ...] = (256, 256), recurrent: int = 128):
        super().__init__()
        self.encoder = nn.Sequential(nn.Linear(state_dim, hidden[0]), nn.ReLU())
        self.gru = nn.GRU(hidden[0], recurrent, batch_first=True)
        layers: list[nn.Module] = []
        width = recurrent
        for size in hidden[1:]:
            layers += [nn.Linear(width, size), nn.ReLU()]
            width = size
        layers.append(nn.Linear(width, n_actions))
        self.head = nn.Sequential(*layers)
        self.recurrent = recurrent

    def forward(self, states: torch.Tensor, memory: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, T, state_dim) states and a (1, B, recurrent) GRU state -> (B, T, n_actions) values, new state."""
        out, memory = self.gru(self.encoder(states), memory)
        return self.head(out), memory


def nstep_fields(rewards: np.ndarray, terminal: bool, n: int, gamma: float) -> tuple[np.ndarray, ...]:
    """Per decision t of one episode (T rewards): the n-step return, whether it ends the episode
    terminally, and how many decisions later its bootstrap state lies (states t + steps).

    Returns (returns (T,), dones (T,), steps (T,)): only the episode's last transition can be
    terminal, so a window is done when it reaches the end of a terminal episode.
    """
    rewards = np.asarray(rewards, dtype=np.float64)
    length = len(rewards)
    returns = np.zeros(length, dtype=np.float32)
    dones = np.zeros(length, dtype=np.float32)
    steps = np.zeros(length, dtype=np.int64)
    for t in range(length):
        k = min(n, length - t)
        returns[t] = float(np.sum(rewards[t : t + k] * gamma ** np.arange(k)))
        steps[t] = k
        dones[t] = float(terminal and t + k == length)
    return returns, dones, steps


@dataclass
class _Episode:
    states: np.ndarray  # (T + 1, state_dim): every state met, the last one the episode's final state
    actions: np.ndarray  # (T,)
    returns: np.ndarray  # (T,) n-step
    dones: np.ndarray  # (T,)
    steps: np.ndarray  # (T,)

    def __len__(self) -> int:
        return len(self.actions)


class EpisodeReplay:
    """Finished episodes, oldest dropped once they hold more than `capacity` transitions."""

    def __init__(self, capacity: int, state_dim: int, n_step: int, gamma: float):
        if capacity < 1:
            raise ValueError(f"capacity must be >= 1, got {capacity}")
        self.capacity, self.state_dim, self.n_step, self.gamma = capacity, state_dim, n_step, gamma
        self.episodes: deque[_Episode] = deque()
        self.size = 0

    def __len__(self) -> int:
        return self.size

    def add_episode(self, states, actions, rewards, terminal: bool) -> None:
        """One finished episode: T + 1 states (the last the final one), T actions and rewards."""
        states = np.asarray(states, dtype=np.float32)
        actions = np.asarray(actions, dtype=np.int64)
        if len(actions) == 0 or states.shape != (len(actions) + 1, self.state_dim):
            raise ValueError(f"need T >= 1 actions and T + 1 states of {self.state_dim}, got {states.shape}")
        returns, dones, steps = nstep_fields(rewards, terminal, self.n_step, self.gamma)
        self.episodes.append(_Episode(states, actions, returns, dones, steps))
        self.size += len(actions)
        while self.size > self.capacity and len(self.episodes) > 1:
            self.size -= len(self.episodes.popleft())

    def sample(self, n_sequences: int, length: int, burn_in: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
        """Windows of `burn_in` + `length` decisions (+ n_step bootstrap states), zero-padded.

        The first decision with a loss is uniform over stored transitions; the window starts up
        to `burn_in` decisions before it (fewer at an episode's start). `mask` marks the
        decisions with a loss; `boot` is the window index of each one's bootstrap state.
        """
        if self.size == 0:
            raise ValueError("cannot sample from an empty episode replay")
        width = burn_in + length + self.n_step
        out: dict[str, np.ndarray] = {
            "states": np.zeros((n_sequences, width, self.state_dim), np.float32),
            "actions": np.zeros((n_sequences, width), np.int64),
            "returns": np.zeros((n_sequences, width), np.float32),
            "dones": np.zeros((n_sequences, width), np.float32),
            "steps": np.ones((n_sequences, width), np.float32),
            "boot": np.zeros((n_sequences, width), np.int64),
            "mask": np.zeros((n_sequences, width), bool),
        }
        lengths = np.array([len(e) for e in self.episodes], dtype=float)
        picks = rng.choice(len(self.episodes), size=n_sequences, p=lengths / lengths.sum())
        for b, pick in enumerate(picks):
            episode = self.episodes[pick]
            first = int(rng.integers(0, len(episode)))
            start = max(0, first - burn_in)
            last = min(first + length, len(episode))  # one past the last decision with a loss
            stop = min(last - 1 + int(episode.steps[last - 1]), len(episode))  # its bootstrap state
            span = slice(start, last)
            out["states"][b, : stop - start + 1] = episode.states[start : stop + 1]
            n = last - start
            out["actions"][b, :n] = episode.actions[span]
            out["returns"][b, :n] = episode.returns[span]
            out["dones"][b, :n] = episode.dones[span]
            out["steps"][b, :n] = episode.steps[span]
            out["boot"][b, :n] = np.arange(n) + episode.steps[span]
            out["mask"][b, first - start : n] = True
        return out


def sequence_targets(
    target_q: torch.Tensor, online_q: torch.Tensor | None, batch: dict[str, torch.Tensor], gamma: float
) -> torch.Tensor:
    """(B, W) n-step double-DQN targets: return + gamma^steps (1 - done) Q'(s_boot, a*).

    target_q, online_q: (B, W, n_actions) over the window; a* from online_q (double DQN) or
    target_q. Entries outside `mask` are meaningless.
    """
    chooser = online_q if online_q is not None else target_q
    boot = batch["boot"]
    best = chooser.gather(1, boot[..., None].expand(-1, -1, chooser.shape[2])).argmax(dim=2)  # (B, W)
    boot_values = target_q.gather(1, boot[..., None].expand(-1, -1, target_q.shape[2]))  # (B, W, A)
    value = boot_values.gather(2, best[..., None]).squeeze(2)
    return batch["returns"] + gamma ** batch["steps"] * (1.0 - batch["dones"]) * value


class EpisodeBuilder:
    """Collects each arena copy's running episode; `add` returns the episode when it ends."""

    def __init__(self, first_states: np.ndarray):
        self.states = [[s] for s in np.asarray(first_states)]
        self.actions: list[list[int]] = [[] for _ in self.states]
        self.rewards: list[list[float]] = [[] for _ in self.states]

    def add(self, i: int, action: int, reward: float, next_state, ended: bool, terminal: bool, new_state=None):
        """Record copy i's step; when `ended`, return (states, actions, rewards, terminal) and start
        its next episode at `new_state`."""
        self.states[i].append(next_state)
        self.actions[i].append(int(action))
        self.rewards[i].append(float(reward))
        if not ended:
            return None
        episode = (np.stack(self.states[i]), np.array(self.actions[i]), np.array(self.rewards[i]), terminal)
        self.states[i], self.actions[i], self.rewards[i] = [new_state], [], []
        return episode
