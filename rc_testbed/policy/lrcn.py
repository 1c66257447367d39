"""LRCN: a per-frame CNN encoder feeding an LSTM (Donahue et al.; Table I "LRCN, 3 stacked").

pixels (B, T, H, W, 3) -> normalise -> fold time into batch (B*T, 3, H, W)
  -> the 2D-CNN's five convs + ELU -> flatten -> dense + ELU      (B*T, hidden)
  -> unfold (B, T, hidden) -> LSTM -> last step's output (B, lstm_hidden)
  -> dense 2 -> tanh -> [steering, throttle] in [-1, 1].

The LSTM runs over the stack only; it starts from zeros on every call, so the
network is stateless and the deployment wrapper only keeps a queue of frames.
"""

from __future__ import annotations

import torch
import torch.nn as nn

from rc_testbed.policy.config import PolicyConfig, conv_output_size
from rc_testbed.policy.layers import PolicyNetwork, conv_stack_2d, normalise_pixels, run_convs


class Lrcn(PolicyNetwork):
    def __init__(self, config: PolicyConfig):
        super().__init__()
        assert config.arch == "lrcn", config.arch
        self.config = config
        self.convs = conv_stack_2d(config.widths)
        self.act = nn.ELU()
        side = conv_output_size(config.input_size)
        self.encode = nn.Sequential(
            nn.Flatten(),  # (B*T, C5*h5*w5)
            nn.Dropout(config.dropout),
            nn.Linear(config.widths[-1] * side * side, config.hidden),
            nn.ELU(),
        )
        self.lstm = nn.LSTM(config.hidden, config.lstm_hidden, batch_first=True)
        self.drop = nn.Dropout(config.dropout)
        self.out = nn.Linear(config.lstm_hidden, 2)

    def conv_maps(self, pixels: torch.Tensor) -> list[torch.Tensor]:
        """Post-activation maps of the encoder, each (B*T, C_i, h_i, w_i), frames in order."""
        x = normalise_pixels(pixels)  # (B, T, 3, H, W)
        return run_convs(self.convs, self.act, x.flatten(0, 1))  # on (B*T, 3, H, W)

    def forward(self, pixels: torch.Tensor) -> torch.Tensor:
        """pixels (B, T, H, W, 3) in [0, 255], oldest first -> (B, 2) in [-1, 1]."""
        B, T = pixels.shape[:2]
        features = self.encode(self.conv_maps(pixels)[-1])  # (B*T, hidden)
        seq, _ = self.lstm(features.view(B, T, -1))  # (B, T, lstm_hidden)
        return torch.tanh(self.out(self.drop(seq[:, -1])))  # (B, 2)
