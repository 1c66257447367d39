"""Training-time image augmentation on frame stacks (numpy uint8 in, float32 out).

Every sample gets one brightness factor and one shift, applied to all frames of
its stack alike, so the temporal signal the 3D-CNN and the LRCN read (how the
scene moves between frames) is left intact. No horizontal flip: the circuit is
driven in one direction with a free passing lane on one side, so a mirrored frame
(even with steering negated) shows a situation the car never meets and would
teach it to pass on the wrong side.
"""

from __future__ import annotations

import numpy as np

BRIGHTNESS_RANGE = (0.7, 1.3)  # multiplicative, per sample


def augment_stack(stack: np.ndarray, rng: np.random.Generator, shift_px: int = 4) -> np.ndarray:
    """stack uint8 (B, T, H, W, 3) -> float32 (B, T, H, W, 3) in [0, 255], brightened and shifted.

    Shifts are integers in [-shift_px, shift_px] on both axes; the uncovered border
    repeats the edge pixels (no black bands the network could key on).
    """
    B, T, H, W, _ = stack.shape
    out = stack
    if shift_px > 0:
        s = shift_px
        padded = np.pad(stack, ((0, 0), (0, 0), (s, s), (s, s), (0, 0)), mode="edge")  # (B, T, H+2s, W+2s, 3)
        dy, dx = rng.integers(-s, s + 1, size=(2, B))
        out = np.empty_like(stack)
        for b in range(B):
            out[b] = padded[b, :, s + dy[b] : s + dy[b] + H, s + dx[b] : s + dx[b] + W]
    gain = rng.uniform(*BRIGHTNESS_RANGE, size=(B, 1, 1, 1, 1)).astype(np.float32)
    return np.clip(out.astype(np.float32) * gain, 0.0, 255.0)
