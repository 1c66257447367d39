"""The Q-network: a small MLP from the sensor state to one value per discrete action.

The report's network: dense(n) - dense(n) with dropout 0.2 - linear outputs, n
from 128 to 1024 (256 looked best). Dropout makes the bootstrapped targets noisy,
so it is a config option, off by default.
"""

from __future__ import annotations

import torch
from torch import nn


class QNetwork(nn.Module):
    def __init__(self, state_dim: int, n_actions: int, hidden: tuple[int, ...] = (256, 256), dropout: float = 0.0):
        super().__init__()
        layers: list[nn.Module] = []
        width = state_dim
        for i, size in enumerate(hidden):
            layers += [nn.Linear(width, size), nn.ReLU()]
            if dropout > 0 and i == len(hidden) - 1:
                layers.append(nn.Dropout(dropout))
            width = size
        layers.append(nn.Linear(width, n_actions))
        self.net = nn.Sequential(*layers)

    def forward(self, states: torch.Tensor) -> torch.Tensor:
        return self.net(states)  # (B, state_dim) -> (B, n_actions)
