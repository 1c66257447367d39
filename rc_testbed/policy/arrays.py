"""An in-memory dataset with the reader's interface, built from plain arrays.

`rc_testbed.data.open_dataset` is the real source of training data; this class
offers the same attributes (`images`, `labels`, `gate`, `episode_id`, `car`,
`segment_start`, `episodes`, `windows`, `stack`, ...) for benchmarks and tests
that need a dataset without a disk, e.g. one whose ungated labels are poisoned.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from rc_testbed.data.view import FULL_FRAME
from rc_testbed.data.windows import segment_starts, valid_window_ends, window_indices


class ArrayDataset:
    crop = FULL_FRAME  # images are whole frames, as given

    def __init__(
        self,
        images: np.ndarray,
        labels: np.ndarray,
        gate: np.ndarray,
        episode_id: np.ndarray,
        car: np.ndarray | None = None,
        meta: dict | None = None,
    ):
        n = len(images)
        if images.dtype != np.uint8 or images.ndim != 4 or images.shape[-1] != 3:
            raise ValueError(f"images must be uint8 (N, H, W, 3), got {images.dtype} {images.shape}")
        if labels.shape != (n, 2) or gate.shape != (n,) or episode_id.shape != (n,):
            raise ValueError("labels (N, 2), gate (N,) and episode_id (N,) must match images")
        self.images = images
        self.labels = labels.astype(np.float32, copy=False)
        self.gate = gate.astype(bool, copy=False)
        self.episode_id = episode_id.astype(np.int32, copy=False)
        self.car = np.zeros(n, np.int32) if car is None else car.astype(np.int32, copy=False)
        self.segment_start = segment_starts(self.episode_id, self.car)
        self.episodes = sorted(int(e) for e in np.unique(self.episode_id))
        self.meta = dict(meta or {})
        # No stored attributes: an episode's source (collected or a DAgger round) follows its index.
        self.episode_attrs: dict[int, dict[str, Any]] = {}

    @property
    def num_frames(self) -> int:
        return len(self.images)

    def windows(self, n_frames: int, stride: int = 1, gated_only: bool = True, episodes=None) -> np.ndarray:
        mask = self.gate.copy() if gated_only else np.ones(self.num_frames, bool)
        if episodes is not None:
            mask &= np.isin(self.episode_id, np.asarray(list(episodes)))
        return valid_window_ends(self.segment_start, n_frames, stride, mask)

    def stack(self, indices: np.ndarray, n_frames: int, stride: int = 1) -> np.ndarray:
        idx = window_indices(indices, self.segment_start, n_frames, stride)  # (B, n_frames)
        return self.images[idx]  # (B, n_frames, H, W, 3)


def synthetic_arrays(
    episodes: int = 4, frames: int = 60, image_size: int = 32, seed: int = 0, gate_every: int = 0
) -> ArrayDataset:
    """A learnable toy dataset: the steering label sets the horizontal position of a
    bright bar, the throttle label its brightness. Labels vary smoothly in time.

    gate_every > 0 leaves every `gate_every`-th frame ungated (the rest are labels).
    """
    rng = np.random.default_rng(seed)
    n = episodes * frames
    t = np.arange(frames)
    per_episode = []
    for _ in range(episodes):
        f1, f2, p1, p2 = rng.uniform(0.03, 0.12), rng.uniform(0.02, 0.08), rng.uniform(0, 6.3), rng.uniform(0, 6.3)
        per_episode.append(np.stack([0.8 * np.sin(f1 * t + p1), 0.8 * np.sin(f2 * t + p2)], axis=1))
    labels = np.concatenate(per_episode).astype(np.float32)
    images = rng.integers(0, 40, size=(n, image_size, image_size, 3), dtype=np.uint8)
    cols = np.arange(image_size)
    for i, (steer, throttle) in enumerate(labels):
        centre = (steer + 1) / 2 * (image_size - 1)
        bar = np.abs(cols - centre) <= max(1, image_size // 16)
        images[i][:, bar, :] = np.uint8(120 + 100 * throttle)
    gate = np.ones(n, bool)
    if gate_every:
        gate[::gate_every] = False
    episode_id = np.repeat(np.arange(episodes, dtype=np.int32), frames)
    return ArrayDataset(images, labels, gate, episode_id)
