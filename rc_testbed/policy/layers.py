"""Pieces shared by the three policy networks: their base class, pixel normalisation and the conv stack."""

from __future__ import annotations

import torch
import torch.nn as nn

from rc_testbed.policy.config import CONV_LAYERS, PolicyConfig


class PolicyNetwork(nn.Module):
    """What every policy network offers its users (checkpoints, inference, saliency).

    The annotations tell the type checker what `nn.Module.__getattr__` hides: each
    network sets `config` and `convs` (its conv modules, in order) in `__init__`.
    """

    config: PolicyConfig
    convs: nn.ModuleList

    def conv_maps(self, pixels: torch.Tensor) -> list[torch.Tensor]:
        """Post-activation maps of every conv layer (each network defines its own)."""
        raise NotImplementedError


def normalise_pixels(x: torch.Tensor) -> torch.Tensor:
    """(B, T, H, W, 3) pixels in [0, 255] (uint8 or float) -> (B, T, 3, H, W) float in [-1, 1].

    This is the paper's "lambda layer": the network owns its normalisation, so every
    caller (training, deployment, saliency) feeds raw camera pixels.
    """
    if x.dim() != 5 or x.shape[-1] != 3:
        raise ValueError(f"expected pixels of shape (B, T, H, W, 3), got {tuple(x.shape)}")
    x = x.permute(0, 1, 4, 2, 3)  # (B, T, 3, H, W)
    return x.float() / 127.5 - 1.0


def conv_stack_2d(widths: tuple[int, ...]) -> nn.ModuleList:
    """The paper's five 2D convs (5x5 s2 three times, 3x3 s1 twice), unpadded."""
    convs, c_in = [], 3
    for (kernel, stride), c_out in zip(CONV_LAYERS, widths):
        convs.append(nn.Conv2d(c_in, c_out, kernel, stride))
        c_in = c_out
    return nn.ModuleList(convs)


def run_convs(convs: nn.ModuleList, act: nn.Module, x: torch.Tensor) -> list[torch.Tensor]:
    """Apply conv -> activation layer by layer; return every post-activation map."""
    maps = []
    for conv in convs:
        x = act(conv(x))
        maps.append(x)
    return maps


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())
