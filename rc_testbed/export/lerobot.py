"""A dataset as a LeRobotDataset v3 (Parquet + MP4), and such an export read back as a `Dataset`.

Each car's stream of an HDF5 episode becomes one LeRobot episode of a one-camera robot,
numbered 0, 1, ... in the reader's flat order (episodes ascending, car 0 then car 1).
The layout is LeRobot's v3.0 (lerobot/datasets/utils.py, lerobot_dataset.py)::

    OUT/meta/info.json        codebase_version "v3.0", fps 25, features, path templates, file limits, totals
    OUT/meta/stats.json       every feature's statistics over all frames (images per channel, in [0, 1])
    OUT/meta/tasks.parquet    one row per task (an episode's plan_item), pandas-indexed by the task text
    OUT/meta/episodes/chunk-000/file-000.parquet  one row per episode: where its rows and frames lie, its stats
    OUT/meta/rc_testbed.json  the source dataset.json, each source episode's attributes, the export settings
    OUT/data/chunk-000/file-000.parquet           one row per frame (a new file past data_files_size_in_mb)
    OUT/videos/observation.images.fisheye/chunk-000/file-000.mp4  the episodes' frames one after another

Features (besides LeRobot's timestamp, frame_index, episode_index, index, task_index):

| key | dtype | shape | meaning |
|---|---|---|---|
| observation.images.fisheye | video | (H, W, 3) | the fisheye camera frame |
| observation.state | float32 | (7,) | speed_mps, x_m, y_m, yaw_rad, progress_m, lateral_offset_m, heading_error_rad |
| action | float32 | (2,) | the labels: the expert's steering, throttle |
| executed_command | float32 | (2,) | what was sent to the car (differs under DART noise or oscillation) |
| gate | bool | (1,) | record button held: a training label; False frames are inputs only |
| mode | uint8 | (1,) | what the expert was doing (SCHEMA.md mode codes) |
| segment | int32 | (1,) | run of video with no reset, renumbered where gated_only leaves gaps |
| time_s | float64 | (1,) | simulation time, s (LeRobot's timestamp is frame_index / fps) |
| source_episode_index, source_car, source_frame_index | int64 | (1,) | where the frame came from |

Names outside `observation.*` and `action` are not policy inputs to LeRobot's policies.
Statistics are LeRobot's (compute_stats.py of release 0.6.1): min, max, mean, std, count and
histogram quantiles q01..q99 per episode, images from ~100 evenly spaced frames per episode,
aggregated count-weighted; computed here in float64.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import asdict, dataclass, field
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np

from rc_testbed import interrupts
from rc_testbed.atomic import StrPath
from rc_testbed.data import read_episode
from rc_testbed.data.reader import dataset_contents
from rc_testbed.data.schema import DatasetError
from rc_testbed.data.writer import episode_path
from rc_testbed.errors import ConfigError
from rc_testbed.export.lerobot_format import (
    CODEBASE_VERSION,
    DATA_PATH,
    EPISODES_PATH,
    FEATURES,
    FPS,
    INFO,
    RC_META,
    ROBOT_TYPE,
    VIDEO_KEY,
    VIDEO_PATH,
    is_lerobot_export,
    optional_imports,
)
from rc_testbed.export.lerobot_reader import open_lerobot_dataset
from rc_testbed.export.lerobot_stats import aggregate_stats, feature_stats, image_stats
from rc_testbed.export.staging import folder_bytes, staged_folder

log = logging.getLogger(__name__)

__all__ = ["VIDEO_KEY", "FileLimits", "LeRobotExport", "export_lerobot", "is_lerobot_export", "open_lerobot_dataset"]


@dataclass(frozen=True)
class VideoCodec:
    """How the frames are encoded: a PyAV encoder, its pixel format and options."""

    name: str
    pix_fmt: str
    options: tuple[tuple[str, str], ...]


# LeRobot's own encoder (AV1, yuv420p, a key frame every 2 frames, preset 12) at crf 22
# instead of its 30: on rendered frames 4:2:0 chroma alone costs about 1.2 levels of mean
# error, crf 30 took it to 2.0 and crf 22 keeps it near 1.7 for a third more bytes.
DEFAULT_CODEC = VideoCodec("libsvtav1", "yuv420p", (("g", "2"), ("crf", "22"), ("preset", "12")))
# H.264 in RGB (High 4:4:4, qp 0): lossless, no colour conversion, so frames decode bit-identical.
LOSSLESS_CODEC = VideoCodec("libx264rgb", "rgb24", (("g", "2"), ("qp", "0"), ("preset", "veryfast")))


@dataclass(frozen=True)
class FileLimits:
    """LeRobot's file settings (its defaults): files per chunk folder, MB per data / video file."""

    chunks_size: int = 1000
    data_files_size_in_mb: float = 100
    video_files_size_in_mb: float = 200


@dataclass(frozen=True)
class LeRobotExport:
    """What `export_lerobot` wrote."""

    out_dir: Path
    episodes: int  # LeRobot episodes (one per car stream with frames)
    frames: int
    source_episodes: int  # HDF5 episodes read
    skipped_streams: int  # car streams with no frame left (gated_only)
    bytes: int  # on disk
    seconds: float  # wall time
    codec: str

    def summary(self) -> str:
        skipped = f" ({self.skipped_streams} car streams had no gated frame)" if self.skipped_streams else ""
        return (
            f"{self.out_dir}: {self.episodes} LeRobot episodes, {self.frames} frames from {self.source_episodes} "
            f"episodes{skipped}; {self.codec}; {self.bytes / 1e6:.1f} MB in {self.seconds:.1f} s"
        )


def select_frames(
    gate: np.ndarray, segment: np.ndarray, gated_only: bool, context: int = 0
) -> tuple[np.ndarray, np.ndarray]:
    """(rows kept, their segment ids) of one car's stream.

    gated_only keeps the gated frames and the `context` frames before each inside its
    segment (their gate stays False: inputs only). A new segment id starts wherever the
    source segment changes or kept rows are not consecutive, so no window spans a gap.
    """
    gate, segment = np.asarray(gate, dtype=bool), np.asarray(segment)
    if not gated_only:
        return np.arange(len(gate), dtype=np.int64), segment.astype(np.int32)
    keep = gate.copy()
    for k in range(1, int(context) + 1):
        keep[:-k] |= gate[k:] & (segment[:-k] == segment[k:])
    rows = np.flatnonzero(keep).astype(np.int64)
    new = np.ones(len(rows), dtype=bool)
    new[1:] = (np.diff(rows) != 1) | (segment[rows[1:]] != segment[rows[:-1]])
    return rows, (np.cumsum(new) - 1).astype(np.int32)


class _ParquetFiles:
    """Tables appended to data/chunk-CCC/file-FFF.parquet, a new file when the next would pass the size limit."""

    def __init__(self, pq: Any, root: Path, limits: FileLimits) -> None:
        self._pq, self._root, self._limits = pq, root, limits
        self._writer: Any = None
        self._path: Path | None = None
        self._rows = 0
        self.chunk, self.file = 0, 0

    def append(self, table: Any) -> tuple[int, int]:
        if self._writer is not None and self._path is not None:
            size = self._path.stat().st_size
            # LeRobot's rule: the file's size plus the new rows at its average size per row.
            if size + size / self._rows * table.num_rows >= self._limits.data_files_size_in_mb * 2**20:
                self.close()
                self.chunk, self.file = _next_file(self.chunk, self.file, self._limits.chunks_size)
        if self._writer is None:
            self._path = self._root / DATA_PATH.format(chunk_index=self.chunk, file_index=self.file)
            self._path.parent.mkdir(parents=True, exist_ok=True)
            self._writer = self._pq.ParquetWriter(self._path, table.schema, compression="snappy", use_dictionary=True)
            self._rows = 0
        self._writer.write_table(table)
        self._rows += table.num_rows
        return self.chunk, self.file

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None


class _VideoFiles:
    """Episodes' frames encoded one after another into one MP4 stream per file (a new file past the size limit)."""

    def __init__(self, av: Any, root: Path, codec: VideoCodec, limits: FileLimits) -> None:
        self._av, self._root, self._codec, self._limits = av, root, codec, limits
        self._container: Any = None
        self._stream: Any = None
        self._frames = 0
        self._bytes = 0
        self.chunk, self.file = 0, 0
        self.first_file: Path | None = None

    def append(self, frames: np.ndarray) -> dict[str, float | int]:
        """Encode uint8 (T, H, W, 3) frames; returns the episode's videos/* metadata."""
        limit = self._limits.video_files_size_in_mb * 2**20
        if self._container is not None and self._bytes + self._bytes / self._frames * len(frames) >= limit:
            self.close()
            self.chunk, self.file = _next_file(self.chunk, self.file, self._limits.chunks_size)
        if self._container is None:
            self._open(*frames.shape[1:3])
        start = self._frames
        with _scheduling_kept():
            for image in frames:
                frame = self._av.VideoFrame.from_ndarray(np.ascontiguousarray(image), format="rgb24")
                if self._codec.pix_fmt != "rgb24":
                    # Area-averaged chroma: about 0.1 levels less error than swscale's bilinear default.
                    frame = frame.reformat(format=self._codec.pix_fmt, interpolation="AREA")
                frame.pts = self._frames
                self._mux(self._stream.encode(frame))
                self._frames += 1
        return {
            f"videos/{VIDEO_KEY}/chunk_index": self.chunk,
            f"videos/{VIDEO_KEY}/file_index": self.file,
            f"videos/{VIDEO_KEY}/from_timestamp": start / FPS,
            f"videos/{VIDEO_KEY}/to_timestamp": self._frames / FPS,
        }

    def _open(self, height: int, width: int) -> None:
        if self._codec.pix_fmt == "yuv420p" and (height % 2 or width % 2):
            raise ConfigError(
                f"{self._codec.name} in yuv420p needs even image sides, not {height}x{width}: export lossless"
            )
        path = self._root / VIDEO_PATH.format(video_key=VIDEO_KEY, chunk_index=self.chunk, file_index=self.file)
        path.parent.mkdir(parents=True, exist_ok=True)
        self.first_file = self.first_file or path
        self._container = self._av.open(str(path), "w")
        self._stream = self._container.add_stream(self._codec.name, rate=FPS, options=dict(self._codec.options))
        self._stream.width, self._stream.height, self._stream.pix_fmt = width, height, self._codec.pix_fmt
        self._stream.time_base = Fraction(1, FPS)
        self._frames = self._bytes = 0

    def _mux(self, packets: Iterable[Any]) -> None:
        for packet in packets:
            self._bytes += packet.size
            self._container.mux(packet)

    def close(self) -> None:
        if self._container is not None:
            with _scheduling_kept():
                self._mux(self._stream.encode())  # flush the frames the encoder still holds
                self._container.close()
            self._container = None

    def abandon(self) -> None:
        if self._container is not None:
            # The folder is being deleted: whatever closing a half-written file raises does not matter.
            with contextlib.suppress(Exception):
                self._container.close()
            self._container = None


@contextlib.contextmanager
def _scheduling_kept() -> Iterator[None]:
    """Give the calling thread back the scheduling policy it had before the encoder ran.

    SVT-AV1 run as root switches the thread that starts it to SCHED_FIFO at priority 99, and
    every process started from that thread afterwards inherits it: a Ray cluster started later
    in the same process once had two real-time agents spinning that starved both cores.
    """
    if not hasattr(os, "sched_getscheduler"):  # not Linux
        yield
        return
    policy, param = os.sched_getscheduler(0), os.sched_getparam(0)
    try:
        yield
    finally:
        if os.sched_getscheduler(0) != policy or os.sched_getparam(0) != param:
            os.sched_setscheduler(0, policy, param)


def _next_file(chunk: int, file: int, chunks_size: int) -> tuple[int, int]:
    """LeRobot's update_chunk_file_indices: the next file, the next chunk folder after chunks_size files."""
    return (chunk + 1, 0) if file == chunks_size - 1 else (chunk, file + 1)


def export_lerobot(
    dataset_dir: StrPath,
    out_dir: StrPath,
    *,
    gated_only: bool = False,
    context: int = 0,
    lossless: bool = False,
    progress: Callable[[str], object] | None = None,
    limits: FileLimits = FileLimits(),
) -> LeRobotExport:
    """Write every complete episode of `dataset_dir` as a LeRobotDataset v3 in `out_dir`.

    gated_only: keep only frames a policy may learn from (gate True), plus `context` frames
    before each inside its segment (gate False: inputs for frame stacks); gaps split segments.
    lossless: H.264 RGB at qp 0 (frames decode bit-identical, ~7x larger) instead of AV1.
    progress(name) is called before each episode file. The export is built in a temporary
    sibling of `out_dir` and renamed into place at the end, so a failed or killed export
    leaves nothing that looks finished. `out_dir` must not exist or be empty (ConfigError);
    a folder that is not a dataset raises DatasetError.
    """
    started = time.perf_counter()
    root, out = Path(dataset_dir), Path(out_dir)
    if int(context) < 0:
        raise ConfigError(f"context must be 0 or more frames, got {context}")
    if context and not gated_only:
        raise ConfigError("context frames are kept around gated frames: use it with gated_only (--gated-only)")
    meta, indices = dataset_contents(root)
    pa, pq, av = optional_imports()
    codec = LOSSLESS_CODEC if lossless else DEFAULT_CODEC
    # SVT-AV1 prints its banner to stderr unless told otherwise (1: errors only).
    os.environ.setdefault("SVT_LOG", "1")
    with staged_folder(out, "LeRobot dataset") as tmp:
        data, video = _ParquetFiles(pq, tmp, limits), _VideoFiles(av, tmp, codec, limits)
        try:
            done = _write_episodes(root, indices, data, video, pa, gated_only, int(context), progress)
            data.close()
            video.close()
        except BaseException:
            data.close()
            video.abandon()
            raise
        if not done.rows:
            raise ConfigError(
                f"{root}: no frame has its record button held (gate), so gated_only leaves nothing; export without it"
            )
        _write_meta(tmp, pa, pq, done)
        settings = {"gated_only": bool(gated_only), "context": int(context), "codec": asdict(codec)}
        rc_meta = {"source": str(root.resolve()), "dataset": meta, "episode_attrs": done.attrs, "export": settings}
        (tmp / RC_META).write_text(json.dumps(rc_meta, indent=2, default=_json_value))
        _write_json(tmp / INFO, _info(av, done, video, limits))  # last: the file that makes it an export
    report = LeRobotExport(
        out_dir=out,
        episodes=len(done.rows),
        frames=done.frames,
        source_episodes=len(indices),
        skipped_streams=done.skipped,
        bytes=folder_bytes(out),
        seconds=time.perf_counter() - started,
        codec=f"{codec.name} {codec.pix_fmt}",
    )
    log.info("%s", report.summary())
    return report


@dataclass
class _Written:
    """What the export has written so far: episode rows, their stats, tasks, source attributes."""

    rows: list[dict[str, Any]] = field(default_factory=list)
    stats: list[dict[str, dict[str, np.ndarray]]] = field(default_factory=list)
    tasks: dict[str, int] = field(default_factory=dict)  # task text -> task_index
    attrs: dict[str, Any] = field(default_factory=dict)  # source episode (as text) -> its attributes
    skipped: int = 0  # car streams with no frame left
    shape: tuple[int, ...] = ()  # H, W, 3

    @property
    def frames(self) -> int:
        return int(self.rows[-1]["dataset_to_index"]) if self.rows else 0


def _write_episodes(
    root: Path,
    indices: list[int],
    data: _ParquetFiles,
    video: _VideoFiles,
    pa: Any,
    gated_only: bool,
    context: int,
    progress: Callable[[str], object] | None,
) -> _Written:
    """Every car stream of every episode into data/ and videos/, in the reader's flat order."""
    done = _Written()
    for e in indices:
        interrupts.raise_if_requested()  # a Ctrl-C a destructor swallowed: nothing is kept half-done
        path = episode_path(root, e)
        if progress is not None:
            progress(path.name)
        episode = read_episode(path)  # every column checked against its checksum
        done.attrs[str(e)] = episode["attrs"]
        task = str(episode["attrs"].get("plan_item", "unknown"))
        for car, columns in enumerate(episode["cars"]):
            kept, segments = select_frames(columns["gate"], columns["segment"], gated_only, context)
            if len(kept) == 0:
                done.skipped += 1
                continue
            images = columns["images"][kept]
            done.shape = done.shape or tuple(images.shape[1:])
            if images.shape[1:] != done.shape:
                raise DatasetError(
                    f"{path}: images are {images.shape[1:3]}, earlier ones {done.shape[:2]}: export apart"
                )
            index, first = len(done.rows), done.frames
            task_index = done.tasks.setdefault(task, len(done.tasks))
            frame_columns = _frame_columns(columns, kept, segments, (e, car, index, first, task_index))
            data_chunk, data_file = data.append(_arrow_table(pa, frame_columns))
            video_meta = video.append(images)
            done.stats.append(
                {VIDEO_KEY: image_stats(images), **{k: feature_stats(frame_columns[k]) for k, _, _ in FEATURES}}
            )
            done.rows.append(
                {
                    "episode_index": index,
                    "tasks": [task],
                    "length": len(kept),
                    "data/chunk_index": data_chunk,
                    "data/file_index": data_file,
                    "dataset_from_index": first,
                    "dataset_to_index": first + len(kept),
                    **video_meta,
                }
            )
    return done


def _frame_columns(
    car: dict[str, np.ndarray], kept: np.ndarray, segments: np.ndarray, ids: tuple[int, ...]
) -> dict[str, np.ndarray]:
    """Every Parquet column of one LeRobot episode, keyed as FEATURES.

    ids: (source episode, source car, LeRobot episode_index, its first global index, task_index).
    """
    source_episode, source_car, episode_index, first_index, task_index = ids
    frame = np.arange(len(kept), dtype=np.int64)

    def stacked(*names: str) -> np.ndarray:
        return np.column_stack([car[n][kept] for n in names]).astype(np.float32)

    return {
        "observation.state": stacked("speed_mps", "pose", "track"),
        "action": stacked("steering", "throttle"),
        "executed_command": stacked("executed_steering", "executed_throttle"),
        "gate": car["gate"][kept].astype(bool),
        "mode": car["mode"][kept].astype(np.uint8),
        "segment": segments.astype(np.int32),
        "time_s": car["time_s"][kept].astype(np.float64),
        "source_episode_index": np.full(len(kept), source_episode, dtype=np.int64),
        "source_car": np.full(len(kept), source_car, dtype=np.int64),
        "source_frame_index": kept.astype(np.int64),
        "timestamp": (frame / FPS).astype(np.float32),  # LeRobot: frame_index / fps inside an episode
        "frame_index": frame,
        "episode_index": np.full(len(kept), episode_index, dtype=np.int64),
        "index": first_index + frame,
        "task_index": np.full(len(kept), task_index, dtype=np.int64),
    }


def _arrow_type(pa: Any, dtype: str) -> Any:
    """The Arrow type of a LeRobot feature dtype (what datasets' Value(dtype) stores)."""
    return pa.bool_() if dtype == "bool" else pa.from_numpy_dtype(np.dtype(dtype))


def _arrow_table(pa: Any, columns: dict[str, np.ndarray]) -> Any:
    """The columns as LeRobot's Parquet schema: scalars plain, vectors fixed-size lists (datasets' Sequence)."""
    arrays = []
    for key, dtype, names in FEATURES:
        flat = pa.array(np.ascontiguousarray(columns[key]).reshape(-1), type=_arrow_type(pa, dtype))
        arrays.append(flat if names is None else pa.FixedSizeListArray.from_arrays(flat, len(names)))
    return pa.Table.from_arrays(arrays, names=[key for key, _, _ in FEATURES])


def _features(shape: tuple[int, ...], video_info: dict[str, Any]) -> dict[str, Any]:
    features: dict[str, Any] = {
        VIDEO_KEY: {
            "dtype": "video",
            "shape": list(shape),
            "names": ["height", "width", "channels"],
            "info": video_info,
        }
    }
    for key, dtype, names in FEATURES:
        features[key] = {"dtype": dtype, "shape": [len(names) if names else 1], "names": list(names) if names else None}
    return features


def _video_info(av: Any, path: Path) -> dict[str, Any]:
    """LeRobot's get_video_info of the first video file."""
    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        return {
            "video.height": stream.height,
            "video.width": stream.width,
            "video.codec": stream.codec_context.codec.canonical_name,
            "video.pix_fmt": stream.pix_fmt,
            "video.is_depth_map": False,
            "video.fps": int(stream.base_rate),
            "video.channels": 3,
            "has_audio": False,
        }


def _info(av: Any, done: _Written, video: _VideoFiles, limits: FileLimits) -> dict[str, Any]:
    """meta/info.json, with exactly the keys LeRobot's DatasetInfo knows."""
    assert video.first_file is not None  # at least one episode was encoded
    return {
        "codebase_version": CODEBASE_VERSION,
        "robot_type": ROBOT_TYPE,
        "total_episodes": len(done.rows),
        "total_frames": done.frames,
        "total_tasks": len(done.tasks),
        "chunks_size": limits.chunks_size,
        "data_files_size_in_mb": limits.data_files_size_in_mb,
        "video_files_size_in_mb": limits.video_files_size_in_mb,
        "fps": FPS,
        "splits": {"train": f"0:{len(done.rows)}"},
        "data_path": DATA_PATH,
        "video_path": VIDEO_PATH,
        "features": _features(done.shape, _video_info(av, video.first_file)),
    }


def _write_meta(tmp: Path, pa: Any, pq: Any, done: _Written) -> None:
    """meta/stats.json, meta/tasks.parquet and the episodes table (one file: a row is a few kB)."""
    _write_json(tmp / "meta" / "stats.json", _serial(aggregate_stats(done.stats)))
    rows = [
        {
            **row,
            **{f"stats/{k}/{s}": v.tolist() for k, st in episode_stats.items() for s, v in st.items()},
            "meta/episodes/chunk_index": 0,
            "meta/episodes/file_index": 0,
        }
        for row, episode_stats in zip(done.rows, done.stats)
    ]
    path = tmp / EPISODES_PATH.format(chunk_index=0, file_index=0)
    path.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(pa.Table.from_pydict({k: [r[k] for r in rows] for k in rows[0]}), path, compression="snappy")
    pq.write_table(_tasks_table(pa, done.tasks), tmp / "meta" / "tasks.parquet")


def _tasks_table(pa: Any, tasks: dict[str, int]) -> Any:
    """What pandas writes for DataFrame({"task_index": ...}, index=tasks): LeRobot reads it with pd.read_parquet."""

    def column(name: str | None, field_name: str | None, kind: str, numpy_type: str) -> dict[str, Any]:
        return {"name": name, "field_name": field_name, "pandas_type": kind, "numpy_type": numpy_type, "metadata": None}

    index = column(None, None, "unicode", "object") | {"metadata": {"encoding": "UTF-8"}}
    pandas_meta = {
        "index_columns": ["__index_level_0__"],
        "column_indexes": [index],
        "columns": [
            column("task_index", "task_index", "int64", "int64"),
            column(None, "__index_level_0__", "unicode", "object"),
        ],
        "creator": {"library": "pyarrow", "version": pa.__version__},
        "pandas_version": "2.2.3",
    }
    table = pa.table({"task_index": pa.array(list(tasks.values()), pa.int64()), "__index_level_0__": list(tasks)})
    return table.replace_schema_metadata({"pandas": json.dumps(pandas_meta)})


def _serial(stats: dict[str, dict[str, np.ndarray]]) -> dict[str, dict[str, Any]]:
    return {k: {s: v.tolist() for s, v in st.items()} for k, st in stats.items()}


def _write_json(path: Path, value: Any) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(value, indent=4, ensure_ascii=False))


def _json_value(value: Any) -> Any:
    """json.dumps' fallback for what HDF5 attributes hold: numpy scalars and arrays."""
    if isinstance(value, np.ndarray | np.generic):
        return value.tolist()
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")
