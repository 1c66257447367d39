"""Batches of frame stacks straight from the in-memory uint8 dataset.

The whole dataset lives in memory as uint8 (N, H, W, 3) at the model's input size
(resized once at load); a batch is one fancy-indexing gather of its windows plus
a float conversion, done on the fly. No worker processes: on these 2-core
machines a gather is far cheaper than the training step it feeds (the training
bench reports the ratio).
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import torch

from rc_testbed.policy.augment import augment_stack


class GateViolation(AssertionError):
    """A batch would have used a frame outside the record gate as a label."""


class WindowLoader:
    """Yields (pixels (B, T, H, W, 3), labels (B, 2)) torch tensors for a set of window ends.

    ends: int64 indices of the LAST frame of each window (as from `ds.windows`);
    every one must be gated, which is checked here and again for every batch.
    Shuffling and augmentation draw from a generator seeded by (seed, epoch), so
    epoch k's batches are the same whether or not a run was resumed before it.
    """

    def __init__(
        self,
        ds,
        ends: np.ndarray,
        n_frames: int,
        frame_stride: int,
        batch_size: int,
        shuffle: bool = False,
        augment: bool = False,
        shift_px: int = 4,
        seed: int = 0,
        label_lead: int = 0,
    ):
        self.ds = ds
        self.ends = np.asarray(ends, dtype=np.int64)
        self.label_lead = label_lead  # labels come from frame end + label_lead (delay-aware targets)
        self.n_frames, self.frame_stride = n_frames, frame_stride
        self.batch_size, self.shuffle, self.augment, self.shift_px, self.seed = (
            batch_size,
            shuffle,
            augment,
            shift_px,
            seed,
        )
        if len(self.ends) == 0:
            raise ValueError("no training windows: no gated frame has enough history in its segment")
        self._check_gate(self.ends)

    def __len__(self) -> int:
        return -(-len(self.ends) // self.batch_size)

    def _check_gate(self, ends: np.ndarray) -> None:
        labelled = ends + self.label_lead
        if not self.ds.gate[labelled].all():
            bad = labelled[~self.ds.gate[labelled]]
            raise GateViolation(f"{len(bad)} label frame(s) outside the record gate, first index {int(bad[0])}")

    def epoch(self, epoch: int = 0) -> Iterator[tuple[torch.Tensor, torch.Tensor]]:
        rng = np.random.default_rng([self.seed, epoch])
        order = rng.permutation(self.ends) if self.shuffle else self.ends
        for start in range(0, len(order), self.batch_size):
            ends = order[start : start + self.batch_size]
            self._check_gate(ends)
            stack = self.ds.stack(ends, self.n_frames, self.frame_stride)  # uint8 (B, T, H, W, 3)
            if self.augment:
                pixels = torch.from_numpy(augment_stack(stack, rng, self.shift_px))
            else:
                pixels = torch.from_numpy(stack).float()
            labelled = ends + self.label_lead
            labels = torch.from_numpy(np.ascontiguousarray(self.ds.labels[labelled], dtype=np.float32))  # (B, 2)
            yield pixels, labels

    __iter__ = epoch
