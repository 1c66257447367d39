"""Read a dataset into flat in-memory arrays for training.

Flat order: episodes ascending, within an episode car 0 then car 1, frames in
time order. Every per-frame array has the same first axis N = `num_frames`.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import h5py
import numpy as np
import numpy.typing as npt

from rc_testbed.data import schema, windows
from rc_testbed.data.frames import FrameStore
from rc_testbed.data.schema import DatasetError
from rc_testbed.data.view import FULL_FRAME, loading_view, prepare_frames
from rc_testbed.data.writer import episode_path, episodes_dir, finished_episodes, read_meta

if TYPE_CHECKING:
    from rc_testbed.atomic import StrPath

_READ_BLOCK = 256  # frames of images decoded (and resized) at a time, to bound memory
_FIX = "delete it and re-run `rc-testbed collect` on this folder, which resumes and rewrites missing episodes"


def _decode_attrs(raw: Any) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in raw.items():
        if isinstance(value, bytes):
            value = value.decode()
        if isinstance(value, np.generic):
            value = value.item()
        if key.endswith("_json"):
            out[key[: -len("_json")]] = json.loads(value)
        elif key == "mode_codes":
            out[key] = json.loads(value)
        else:
            out[key] = value
    return out


def _dataset(f: h5py.File, path: str, col: schema.Column) -> h5py.Dataset:
    if path not in f:
        raise KeyError(f"column {path!r} missing")
    ds = f[path]
    if ds.dtype != np.dtype(col.dtype):
        raise KeyError(f"column {path!r} has dtype {ds.dtype}, schema says {col.dtype}")
    return ds


def _read_checked(ds: h5py.Dataset) -> np.ndarray:
    """The whole column, checked against the checksum written with it (schema version 2)."""
    values: np.ndarray = ds[...]
    schema.check_column_digest(values, _stored_digest(ds), ds.name)
    return values


def _stored_digest(ds: h5py.Dataset) -> str | None:
    digest = ds.attrs.get(schema.CHECKSUM_ATTR)
    return digest.decode() if isinstance(digest, bytes) else digest


def _wrap(path: Path, err: Exception) -> DatasetError:
    return DatasetError(
        f"{path}: cannot read episode ({type(err).__name__}: {err}). The file is damaged or incomplete: {_FIX}."
    )


def read_episode(path: StrPath) -> dict[str, Any]:
    """Read one episode file completely: {"cars": [dict], "state": dict, "attrs": dict}.

    Every column is checked against its stored checksum (schema version 2), so this
    is also the check `rc-testbed verify` makes. Raises DatasetError naming the file
    if it is damaged or off-schema.
    """
    path = Path(path)
    with _episode_file(path) as (f, attrs):
        cars = [
            {name: _read_checked(ds) for name, ds in _car_datasets(f, c).items()} for c in range(int(attrs["num_cars"]))
        ]
        state = {col.name: _read_checked(_dataset(f, f"state/{col.name}", col)) for col in schema.STATE_COLUMNS}
    return {"cars": cars, "state": state, "attrs": attrs}


@contextmanager
def _episode_file(path: Path) -> Iterator[tuple[h5py.File, dict[str, Any]]]:
    """An episode file opened for reading, its attributes decoded and its version checked.

    Any failure inside the block (a missing column, a bad checksum, HDF5's own errors)
    becomes one DatasetError that names the file and says how to fix it.
    """
    try:
        with h5py.File(path, "r") as f:
            attrs = _decode_attrs(f.attrs)
            _check_version(path, attrs)
            yield f, attrs
    except schema.ChecksumMismatch as err:
        raise _wrap(path, err) from err
    except DatasetError:
        raise
    except (OSError, KeyError, ValueError, RuntimeError) as err:
        raise _wrap(path, err) from err


def _car_datasets(f: h5py.File, car: int) -> dict[str, h5py.Dataset]:
    """Every column of one car, checked for presence and dtype (not read yet)."""
    group = schema.car_group(car)
    return {col.name: _dataset(f, f"{group}/{col.name}", col) for col in schema.CAR_COLUMNS}


def _check_version(path: Path, attrs: dict[str, Any]) -> None:
    schema.check_readable(attrs.get("schema_version"), path)


@dataclass(eq=False)
class Dataset:
    """Flat in-memory view of a dataset; see module docstring for the order.

    images uint8 (N,H,W,3), a FrameStore indexed the same way (image_cache_mb), or None
    (load_images=False); labels float32 (N,2)
    [steering, throttle]; executed float32 (N,2); gate bool; episode_id int32;
    car int8; segment int32 (id within the car's episode); segment_start int64;
    mode uint8; speed_mps float32 m/s; pose float32 (N,3) m,m,rad; track float32
    (N,3) m,m,rad; time_s float64 s.
    """

    dataset_dir: Path
    meta: dict[str, Any]
    episodes: list[int]
    episode_attrs: dict[int, dict[str, Any]]
    images: np.ndarray | FrameStore | None
    labels: np.ndarray
    executed: np.ndarray
    gate: np.ndarray
    episode_id: np.ndarray
    car: np.ndarray
    segment: np.ndarray
    segment_start: np.ndarray
    mode: np.ndarray
    speed_mps: np.ndarray
    pose: np.ndarray
    track: np.ndarray
    time_s: np.ndarray
    mode_names: dict[int, str] = field(default_factory=lambda: dict(schema.MODE_NAMES))
    crop: tuple[float, ...] = FULL_FRAME  # (top, bottom, left, right) kept of each frame while loading

    @property
    def num_frames(self) -> int:
        return int(self.labels.shape[0])

    def windows(
        self, n_frames: int, stride: int = 1, gated_only: bool = True, episodes: Iterable[int] | None = None
    ) -> np.ndarray:
        """int64 indices of window end frames whose whole window lies in one segment.

        gated_only: keep only ends whose gate is set (earlier frames are inputs only).
        episodes: restrict to these episode indices (e.g. a train/validation split).
        """
        mask = self.gate.copy() if gated_only else np.ones(self.num_frames, dtype=bool)
        if episodes is not None:
            mask &= np.isin(self.episode_id, np.asarray(list(episodes), dtype=np.int64))
        return windows.valid_window_ends(self.segment_start, n_frames, stride, mask)

    def stack(self, indices: npt.ArrayLike, n_frames: int, stride: int = 1) -> np.ndarray:
        """uint8 (B, n_frames, H, W, 3) frame stacks ending at `indices`, oldest first."""
        if self.images is None:
            raise ValueError("dataset was opened with load_images=False")
        idx = windows.window_indices(indices, self.segment_start, n_frames, stride)
        frames: np.ndarray = self.images[idx]
        return frames


def dataset_contents(root: Path, episodes: Iterable[int] | None = None) -> tuple[dict[str, Any], list[int]]:
    """(dataset.json, the complete episodes asked for, ascending): what every reader checks first.

    DatasetError, one line that says what to do, for a file, a missing folder, a
    version this rc_testbed cannot read, a requested episode that is missing, or none.
    """
    if root.exists() and not root.is_dir():
        raise DatasetError(f"{root} is a file, not a dataset folder (one made by `rc-testbed collect --out DIR`)")
    if not root.is_dir():
        raise DatasetError(f"dataset folder {root} does not exist (run `rc-testbed collect --out {root}` first)")
    meta = read_meta(root)
    schema.check_readable(meta.get("schema_version"), root, "dataset ")
    available = finished_episodes(root)
    if episodes is None:
        chosen = sorted(available)
    else:
        chosen = sorted({int(e) for e in episodes})
        missing = sorted(set(chosen) - available)
        if missing:
            raise DatasetError(f"{root}: requested episode(s) {missing} not found in {episodes_dir(root)}")
    if not chosen:
        raise DatasetError(f"{root}: no complete episodes in {episodes_dir(root)} (run or resume `rc-testbed collect`)")
    return meta, chosen


def open_dataset(
    dataset_dir: StrPath,
    image_size: int | Sequence[int] | None = None,
    episodes: Iterable[int] | None = None,
    *,
    load_images: bool = True,
    crop: Sequence[float] = FULL_FRAME,
    image_cache_mb: float | None = None,
) -> Dataset:
    """Load a dataset folder into memory (its images too, unless `image_cache_mb` is given).

    image_size: None (as stored), an int (square) or (height, width) in pixels;
    frames are resized with cv2.INTER_AREA while loading.
    crop: (top, bottom, left, right) fractions kept before the resize
    (rc_testbed.data.view), as a policy's `crop`; the whole frame by default.
    episodes: iterable of episode indices to load (default: all complete ones).
    load_images: False skips the image columns (fast, for summaries).
    image_cache_mb: None decodes every frame into one array now; a number gives a
    `FrameStore` (rc_testbed.data.frames) that decodes frames when they are indexed and
    keeps at most that many MiB of them, for datasets larger than memory. Either way
    every image column's checksum is verified here (one streaming pass).
    """
    root = Path(dataset_dir)
    meta, chosen = dataset_contents(root, episodes)
    size, crop = loading_view(image_size, crop)

    small_names = [c.name for c in schema.CAR_COLUMNS if c.name != "images"]
    parts: dict[str, list[np.ndarray]] = {n: [] for n in small_names + ["episode_id", "car"]}
    episode_attrs: dict[int, dict[str, Any]] = {}
    layout: list[tuple[Path, int, int, tuple[int, ...]]] = []  # (path, car, n_frames, image HxW) for the image pass
    for e in chosen:
        path = episode_path(root, e)
        with _episode_file(path) as (f, attrs):
            episode_attrs[e] = attrs
            for c in range(int(attrs["num_cars"])):
                cols = _car_datasets(f, c)
                t = cols["steering"].shape[0]
                for n in small_names:
                    parts[n].append(_read_checked(cols[n]))
                parts["episode_id"].append(np.full(t, e, dtype=np.int32))
                parts["car"].append(np.full(t, c, dtype=np.int8))
                layout.append((path, c, t, tuple(cols["images"].shape[1:3])))

    flat = {n: np.concatenate(v) for n, v in parts.items()}
    images: np.ndarray | FrameStore | None = None
    if load_images and image_cache_mb is not None:
        for path, c, t, _ in layout:
            with _episode_file(path) as (f, _):
                for _block in _checked_blocks(f[f"{schema.car_group(c)}/images"], t):
                    pass
        images = FrameStore(layout, _common_size(layout, size), crop, cache_mb=image_cache_mb)
    elif load_images:
        images = _load_images(layout, size, crop)
    return Dataset(
        dataset_dir=root,
        meta=meta,
        episodes=chosen,
        episode_attrs=episode_attrs,
        images=images,
        labels=np.stack([flat["steering"], flat["throttle"]], axis=1).astype(np.float32),
        executed=np.stack([flat["executed_steering"], flat["executed_throttle"]], axis=1).astype(np.float32),
        gate=flat["gate"],
        episode_id=flat["episode_id"],
        car=flat["car"],
        segment=flat["segment"],
        segment_start=windows.segment_starts(flat["episode_id"], flat["car"], flat["segment"]),
        mode=flat["mode"],
        speed_mps=flat["speed_mps"],
        pose=flat["pose"],
        track=flat["track"],
        time_s=flat["time_s"],
        crop=crop,
    )


def _load_images(
    layout: list[tuple[Path, int, int, tuple[int, ...]]],
    size: tuple[int, ...] | None,
    crop: Sequence[float] = FULL_FRAME,
) -> np.ndarray:
    h, w = _common_size(layout, size)
    total = sum(t for _, _, t, _ in layout)
    # Preallocate once: concatenating per-episode arrays would double peak memory.
    try:
        out = np.empty((total, h, w, 3), dtype=np.uint8)
    except MemoryError:
        raise DatasetError(
            f"decoding the dataset's {total} frames at {h}x{w} needs {total * h * w * 3 / 2**30:.1f} GiB, more "
            "than this process may allocate: stream them instead (rc-testbed train --image-cache-mb 512, "
            "or open_dataset(..., image_cache_mb=512))"
        ) from None
    pos = 0
    for path, c, t, _ in layout:
        with _episode_file(path) as (f, _):
            for s, block in _checked_blocks(f[f"{schema.car_group(c)}/images"], t):
                out[pos + s : pos + s + len(block)] = block if size is None else prepare_frames(block, size, crop)
        pos += t
    return out


def _common_size(layout: list[tuple[Path, int, int, tuple[int, ...]]], size: tuple[int, ...] | None) -> tuple[int, int]:
    shapes = {hw for *_, hw in layout}
    if size is None and len(shapes) > 1:
        raise DatasetError(f"episodes store images of different sizes {sorted(shapes)}; pass image_size")
    h, w = size if size is not None else shapes.pop()
    return int(h), int(w)


def _checked_blocks(ds: h5py.Dataset, t: int) -> Iterator[tuple[int, np.ndarray]]:
    """(start, frames) blocks of an image column; ChecksumMismatch after the last one if they differ from the stored digest."""
    expected = _stored_digest(ds)
    digest = hashlib.sha256()
    for s in range(0, t, _READ_BLOCK):
        block = ds[s : min(s + _READ_BLOCK, t)]
        digest.update(np.ascontiguousarray(block).tobytes())
        yield s, block
    if expected is not None and digest.hexdigest() != expected:
        raise schema.ChecksumMismatch(f"column {ds.name!r} fails its checksum")
