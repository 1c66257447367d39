"""2D-CNN: the paper's single-frame baseline (Table I: "2D-CNN, 1 stacked").

pixels (B, 1, H, W, 3) -> normalise -> five convs (24/32/64/64/64 in the paper,
ELU) -> flatten -> dense + ELU -> dense 2 -> tanh -> [steering, throttle] in [-1, 1].

The paper's Fig. 3 says "linear output activation ... so the control values fall
into a range of -1 to 1"; a linear layer cannot promise that range, tanh does, and
the deployment loop relies on it.
"""

from __future__ import annotations

import torch
import torch.nn as nn

from rc_testbed.policy.config import PolicyConfig, conv_output_size
from rc_testbed.policy.layers import PolicyNetwork, conv_stack_2d, normalise_pixels, run_convs


class Cnn2d(PolicyNetwork):
    def __init__(self, config: PolicyConfig):
        super().__init__()
        assert config.arch == "cnn2d", config.arch
        self.config = config
        self.convs = conv_stack_2d(config.widths)
        self.act = nn.ELU()
        side = conv_output_size(config.input_size)
        self.head = nn.Sequential(
            nn.Flatten(),  # (B, C*h*w)
            nn.Dropout(config.dropout),
            nn.Linear(config.widths[-1] * side * side, config.hidden),
            nn.ELU(),
            nn.Dropout(config.dropout),
            nn.Linear(config.hidden, 2),  # (B, 2)
        )

    def conv_maps(self, pixels: torch.Tensor) -> list[torch.Tensor]:
        """Post-activation maps of every conv layer, each (B, C_i, h_i, w_i), for the newest frame."""
        x = normalise_pixels(pixels)[:, -1]  # (B, 3, H, W)
        return run_convs(self.convs, self.act, x)

    def forward(self, pixels: torch.Tensor) -> torch.Tensor:
        """pixels (B, T, H, W, 3) in [0, 255] -> (B, 2) in [-1, 1]; only the newest frame is used."""
        features = self.conv_maps(pixels)[-1]  # (B, C5, h5, w5)
        return torch.tanh(self.head(features))
