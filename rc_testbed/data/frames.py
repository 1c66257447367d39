"""Frames decoded on demand, for datasets larger than memory.

`open_dataset(..., image_cache_mb=M)` gives a `FrameStore` as `Dataset.images`
instead of one decoded array: it is indexed like that array (`images[i]`,
`images[index_array]` of any shape), but it reads each frame from its episode file
only when asked (HDF5 stores one compressed chunk per frame, so one frame costs one
chunk), resizes it as the in-memory reader would, and keeps at most M MiB of decoded
frames, dropping the least recently used first. Training's frame stacks overlap in
time, so a small cache already serves most reads.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import numpy.typing as npt

from rc_testbed.data import schema
from rc_testbed.data.view import FULL_FRAME, prepare_frames

# (episode file, car, frames, stored H x W): one image column, in the dataset's flat order.
Layout = list[tuple[Path, int, int, tuple[int, ...]]]
OPEN_FILES = 16  # HDF5 files kept open at once (each holds a chunk cache of its own)


class FrameStore:
    """uint8 frames (N, h, w, 3) read from the episode files on demand, with a bounded LRU cache."""

    dtype = np.dtype(np.uint8)
    ndim = 4

    def __init__(
        self, layout: Layout, size: tuple[int, int], crop: Sequence[float] = FULL_FRAME, cache_mb: float = 256
    ):
        if not cache_mb > 0:
            raise ValueError(f"image cache must be > 0 MiB, got {cache_mb}")
        self._layout = layout
        self._starts = np.cumsum([0] + [t for _, _, t, _ in layout])
        self._size = (int(size[0]), int(size[1]))
        self._crop = tuple(crop)
        self.shape = (int(self._starts[-1]), *self._size, 3)
        self._frame_bytes = self._size[0] * self._size[1] * 3
        self.capacity_frames = max(1, int(cache_mb * 2**20) // self._frame_bytes)
        self._cache: OrderedDict[int, np.ndarray] = OrderedDict()
        self._files: OrderedDict[Path, h5py.File] = OrderedDict()
        self.reads = 0  # frames decoded from disk (a miss each), for tests and benchmarks

    def __len__(self) -> int:
        return self.shape[0]

    @property
    def nbytes(self) -> int:
        """Bytes the whole decoded array would take (what this store avoids holding)."""
        return self.shape[0] * self._frame_bytes

    @property
    def cached_bytes(self) -> int:
        return len(self._cache) * self._frame_bytes

    def __getitem__(self, index: Any) -> np.ndarray:
        if isinstance(index, slice):
            index = np.arange(self.shape[0])[index]
        positions = np.asarray(index, dtype=np.int64)
        if positions.size and (positions.min() < -self.shape[0] or positions.max() >= self.shape[0]):
            raise IndexError(f"frame index out of range for {self.shape[0]} frames")
        positions = np.where(positions < 0, positions + self.shape[0], positions)
        flat = positions.reshape(-1)
        unique = np.unique(flat)
        frames = self._frames(unique)
        gathered = frames[np.searchsorted(unique, flat)]
        return gathered.reshape(*positions.shape, *self.shape[1:])

    def _frames(self, unique: npt.NDArray[np.int64]) -> np.ndarray:
        """Decoded frames for sorted unique positions (from the cache, else from disk)."""
        out = np.empty((len(unique), *self.shape[1:]), dtype=np.uint8)
        missing = []
        for i, position in enumerate(unique.tolist()):
            frame = self._cache.get(position)
            if frame is None:
                missing.append(i)
            else:
                self._cache.move_to_end(position)
                out[i] = frame
        if missing:
            wanted = unique[missing]
            parts = np.searchsorted(self._starts, wanted, side="right") - 1
            for part in np.unique(parts):
                rows = np.asarray(missing)[parts == part]
                local = (unique[rows] - self._starts[part]).tolist()
                out[rows] = self._decode(int(part), local)
            for i in missing:
                self._remember(int(unique[i]), out[i].copy())
        return out

    def _decode(self, part: int, local: list[int]) -> np.ndarray:
        path, car, _, _ = self._layout[part]
        column = self._file(path)[f"{schema.car_group(car)}/images"]
        block = column[local]  # increasing unique indices: one chunk read per frame
        self.reads += len(local)
        return prepare_frames(block, self._size, self._crop)

    def _remember(self, position: int, frame: np.ndarray) -> None:
        self._cache[position] = frame
        while len(self._cache) > self.capacity_frames:
            self._cache.popitem(last=False)

    def _file(self, path: Path) -> h5py.File:
        handle = self._files.get(path)
        if handle is None:
            handle = self._files[path] = h5py.File(path, "r")
            while len(self._files) > OPEN_FILES:
                _, oldest = self._files.popitem(last=False)
                oldest.close()
        else:
            self._files.move_to_end(path)
        return handle

    def close(self) -> None:
        for handle in self._files.values():
            handle.close()
        self._files.clear()
        self._cache.clear()

    def __getstate__(self) -> dict[str, Any]:
        # Open HDF5 handles do not travel: a copy (e.g. in another process) reopens what it reads.
        state = dict(self.__dict__)
        state["_files"], state["_cache"] = OrderedDict(), OrderedDict()
        return state
