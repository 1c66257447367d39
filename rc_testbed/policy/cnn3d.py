"""3D-CNN: the paper's OP-CAS network on a stack of frames (Fig. 3, Table I "3 stacked").

pixels (B, T, H, W, 3) -> normalise -> (B, 3, T, H, W)
  -> three Conv3d, kernel (kt5, 5, 5), stride (1, 2, 2)   24/32/64 channels (paper)
  -> two   Conv3d, kernel (kt3, 3, 3), stride (1, 1, 1)   64/64 channels
  -> ELU after each -> flatten (C * T * h * w) -> dense + ELU -> dense 2 -> tanh.

Temporal kernels. The paper's kernels are 5 (and 3) deep in time but it stacks only
2-3 frames, so a literal valid 5-deep kernel cannot fit. We keep the time axis at
T with 'same' zero padding and use the smallest odd depth that lets every output
step see every input frame, capped at the paper's depth:
    kt = min(paper_depth, 2 * T - 1),   temporal padding (kt - 1) / 2.
For T = 3 this is exactly the paper's 5x5x5 (and 3x3x3) kernels; T = 2 gives 3 and
3; T = 1 degenerates to a 2D-CNN. Padded time steps read zeros, i.e. mid-grey
after normalisation.

The flatten is C5 * T * h5 * w5 (64 * 3 * 13 * 13 = 32448 at 160 px in the paper
preset); the paper's "1152" is the dense layer's width, which the preset keeps.
"""

from __future__ import annotations

import torch
import torch.nn as nn

from rc_testbed.policy.config import CONV_LAYERS, PolicyConfig, conv_output_size
from rc_testbed.policy.layers import PolicyNetwork, normalise_pixels, run_convs


def temporal_kernel(paper_depth: int, n_frames: int) -> int:
    """Depth of a temporal kernel over `n_frames` frames (odd, <= paper_depth)."""
    return min(paper_depth, 2 * n_frames - 1)


class Cnn3d(PolicyNetwork):
    def __init__(self, config: PolicyConfig):
        super().__init__()
        assert config.arch == "cnn3d", config.arch
        self.config = config
        T = config.n_frames
        convs, c_in = [], 3
        for (kernel, stride), c_out in zip(CONV_LAYERS, config.widths):
            kt = temporal_kernel(kernel, T)
            convs.append(nn.Conv3d(c_in, c_out, (kt, kernel, kernel), (1, stride, stride), ((kt - 1) // 2, 0, 0)))
            c_in = c_out
        self.convs = nn.ModuleList(convs)
        self.act = nn.ELU()
        side = conv_output_size(config.input_size)
        self.head = nn.Sequential(
            nn.Flatten(),  # (B, C5*T*h5*w5)
            nn.Dropout(config.dropout),
            nn.Linear(config.widths[-1] * T * side * side, config.hidden),
            nn.ELU(),
            nn.Dropout(config.dropout),
            nn.Linear(config.hidden, 2),  # (B, 2)
        )

    def conv_maps(self, pixels: torch.Tensor) -> list[torch.Tensor]:
        """Post-activation maps of every conv layer, each (B, C_i, T, h_i, w_i)."""
        if pixels.shape[1] != self.config.n_frames:
            raise ValueError(f"cnn3d expects {self.config.n_frames} frames, got {pixels.shape[1]}")
        x = normalise_pixels(pixels).transpose(1, 2)  # (B, 3, T, H, W)
        return run_convs(self.convs, self.act, x)

    def forward(self, pixels: torch.Tensor) -> torch.Tensor:
        """pixels (B, T, H, W, 3) in [0, 255], oldest first -> (B, 2) in [-1, 1]."""
        features = self.conv_maps(pixels)[-1]  # (B, C5, T, h5, w5)
        return torch.tanh(self.head(features))
