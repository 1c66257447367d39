"""Frame-stack windows over flat arrays, as pure functions (diffusion_policy style).

All frames of all cars of all episodes are concatenated into one flat axis. A
*segment* is a contiguous run of one car's video with no reset; `segment_start[i]`
is the flat index of the first frame of frame i's segment. A window ending at i
with `n_frames` frames spaced `stride` apart covers

    i - (n_frames - 1) * stride, ..., i - stride, i

and is valid when its oldest frame still lies in i's segment. Because segments are
contiguous, that single comparison guarantees the window never crosses a segment,
car or episode boundary.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt


def segment_starts(*keys: np.ndarray) -> np.ndarray:
    """Flat index of each frame's segment start, from per-frame key columns.

    A new segment begins wherever any key changes from the previous frame
    (e.g. keys = episode_id, car, segment). Returns int64 (N,).
    """
    if not keys:
        raise ValueError("need at least one key column")
    n = len(keys[0])
    if any(len(k) != n for k in keys):
        raise ValueError("key columns differ in length")
    boundary = np.zeros(n, dtype=bool)
    if n:
        boundary[0] = True
        for k in keys:
            k = np.asarray(k)
            boundary[1:] |= k[1:] != k[:-1]
    # Carry each boundary's own index forward to every frame after it.
    starts = np.where(boundary, np.arange(n, dtype=np.int64), 0)
    return np.maximum.accumulate(starts) if n else starts


def _check_stack_args(n_frames: int, stride: int) -> None:
    if int(n_frames) < 1:
        raise ValueError(f"n_frames must be >= 1, got {n_frames}")
    if int(stride) < 1:
        raise ValueError(f"stride must be >= 1, got {stride}")


def window_offsets(n_frames: int, stride: int = 1) -> np.ndarray:
    """Offsets from a window's last frame, oldest first: int64 (n_frames,), last is 0."""
    _check_stack_args(n_frames, stride)
    return -np.arange(n_frames - 1, -1, -1, dtype=np.int64) * int(stride)


def valid_window_ends(
    segment_start: np.ndarray, n_frames: int, stride: int = 1, mask: np.ndarray | None = None
) -> np.ndarray:
    """Indices i whose whole window lies in one segment (and, if given, mask[i]).

    segment_start: int (N,) as from `segment_starts`.
    mask: optional bool (N,), e.g. the gate, applied to the window's last frame
    only (earlier frames are inputs, not labels). Returns sorted int64 indices.
    """
    _check_stack_args(n_frames, stride)
    segment_start = np.asarray(segment_start, dtype=np.int64)
    idx = np.arange(len(segment_start), dtype=np.int64)
    ok = idx - (int(n_frames) - 1) * int(stride) >= segment_start
    if mask is not None:
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != ok.shape:
            raise ValueError(f"mask shape {mask.shape} != segment_start shape {ok.shape}")
        ok &= mask
    ends: np.ndarray = idx[ok]
    return ends


def window_indices(ends: npt.ArrayLike, segment_start: np.ndarray, n_frames: int, stride: int = 1) -> np.ndarray:
    """Flat frame indices of each window, oldest first: int64 (B, n_frames).

    Raises ValueError if any window would leave its segment, so a caller cannot
    silently stack frames from two different videos.
    """
    ends = np.asarray(ends, dtype=np.int64).reshape(-1)
    segment_start = np.asarray(segment_start, dtype=np.int64)
    if ends.size and (ends.min() < 0 or ends.max() >= len(segment_start)):
        raise ValueError(f"window end out of range [0, {len(segment_start)})")
    idx: np.ndarray = ends[:, None] + window_offsets(n_frames, stride)[None, :]  # (B, n_frames)
    bad = idx[:, 0] < segment_start[ends]
    if np.any(bad):
        raise ValueError(
            f"{int(bad.sum())} window(s) cross a segment boundary (first end index "
            f"{int(ends[bad][0])}); choose ends with valid_window_ends"
        )
    return idx
