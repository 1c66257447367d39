"""A dataset as DonkeyCar tubs (tub v2): one tub per car, read by `donkey train --tub OUT/car0`.

Layout, as DonkeyCar's `donkeycar/parts/tub_v2.py` and `datastore_v2.py` (5.x) write it::

    OUT/car0/manifest.json                 five JSON lines: inputs, types, user metadata,
                                           manifest metadata (created_at, sessions), catalog
                                           metadata (paths, current_index, max_len, deleted_indexes)
    OUT/car0/catalog_0.catalog             one record per line: json.dumps(record, sort_keys=True)
    OUT/car0/catalog_0.catalog_manifest    one JSON line: path, created_at, start_index, line_lengths
    OUT/car0/images/0_cam_image_array_.jpg the frame of record 0 (`Tub._image_file_name`)

Each record carries DonkeyCar's keys (`cam/image_array`, `user/angle`, `user/throttle`,
`user/mode`, `_index`, `_session_id`, `_timestamp_ms`) plus our own columns under `rc/`,
declared in the manifest's inputs and types like any other part's output.

Sessions: one per (episode, segment) of the car, numbered from 0 in DonkeyCar's
`YY-MM-DD_N` form, dated by the dataset's `created` (UTC). Timestamps are that moment
plus simulated time, sessions laid end to end, so they increase through the tub.

Breaks: DonkeyCar's sequence models (`Collator`, for rnn and 3d pilots) join records
whose `_index` values are consecutive. Wherever two records are not consecutive frames of
one segment (a new episode, a reset, frames left out by `gated_only`), a placeholder line
marked deleted (in `deleted_indexes`, as DonkeyCar's own delete does) separates them, so
no sequence spans a reset. Its content is the previous record with `__empty__` set, the
marker Collator also checks: restored by hand, it is a harmless duplicate frame.
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import IO, Any

import cv2
import numpy as np

from rc_testbed import interrupts
from rc_testbed.atomic import StrPath
from rc_testbed.data import read_episode, schema
from rc_testbed.data.reader import dataset_contents
from rc_testbed.data.writer import episode_path
from rc_testbed.errors import ConfigError
from rc_testbed.export.staging import folder_bytes, staged_folder

log = logging.getLogger(__name__)

CATALOG_MAX_LEN = 1000  # DonkeyCar's Tub(max_catalog_len=1000): records per catalog file
MANIFEST_NAME = "manifest.json"
IMAGES_DIRNAME = "images"
IMAGE_KEY = "cam/image_array"
EMPTY_KEY = "__empty__"  # DonkeyCar's Collator never joins a record carrying this key

# (key, DonkeyCar type) of every record field, in manifest order: DonkeyCar's own
# driving inputs first (its templates' order), then this dataset's columns.
FIELDS: tuple[tuple[str, str], ...] = (
    (IMAGE_KEY, "image_array"),
    ("user/angle", "float"),  # -1 full left, +1 full right (DonkeyCar's sign; see donkey_angle)
    ("user/throttle", "float"),  # +1 full forward, as ours
    ("user/mode", "str"),  # always "user": the labels are the expert's, as a human's would be
    ("rc/gate", "boolean"),  # record button held: a training label (all True under gated_only)
    ("rc/mode", "int"),  # mode code (SCHEMA.md)
    ("rc/mode_name", "str"),
    ("rc/episode", "int"),
    ("rc/segment", "int"),
    ("rc/frame", "int"),  # row in the episode file
    ("rc/plan_item", "str"),
    ("rc/time_s", "float"),  # simulation time, s
    ("rc/speed_mps", "float"),
    ("rc/executed_angle", "float"),  # the steering sent to the car, DonkeyCar's sign
    ("rc/executed_throttle", "float"),
    ("rc/pose", "vector"),  # x_m, y_m, yaw_rad
    ("rc/track", "vector"),  # progress_m, lateral_offset_m, heading_error_rad
)
INPUTS = [key for key, _ in FIELDS]
TYPES = [kind for _, kind in FIELDS]


@dataclass(frozen=True)
class TubExport:
    """What `export_tub` wrote: one tub per car that has at least one record."""

    out_dir: Path
    tubs: tuple[Path, ...]  # OUT/car{c}
    records: tuple[int, ...]  # per tub: what DonkeyCar's len(Tub) and TubDataset give
    sessions: tuple[int, ...]  # per tub
    skipped_cars: tuple[int, ...]  # cars with no record (gated_only, never recorded): no tub
    bytes: int  # on disk, images and catalogs
    seconds: float  # wall time

    def summary(self) -> str:
        parts = ", ".join(
            f"{p.name} {n} records in {s} sessions" for p, n, s in zip(self.tubs, self.records, self.sessions)
        )
        skipped = f"; no records for car {list(self.skipped_cars)}" if self.skipped_cars else ""
        return f"{self.out_dir}: {parts}{skipped}; {self.bytes / 1e6:.1f} MB in {self.seconds:.1f} s"


def donkey_angle(steering: float) -> float:
    """Our steering as DonkeyCar's `user/angle`: the negation.

    Ours is positive to the left (rc_testbed/world/commands.py: the bicycle angle
    s * max_steer_rad is positive to the left; tests/test_world_car.py checks that
    positive steering turns the car left). DonkeyCar's is -1 full left, +1 full right
    (donkeycar/parts/actuator.py `PWMSteering.LEFT_ANGLE = -1`, kinematics.py
    "-1 full left ... 1 is full right"). A pilot trained on the tub then steers a
    DonkeyCar the way the expert steered ours. Adding 0.0 turns -0.0 into 0.0.
    """
    return -_f32(steering) + 0.0


def _f32(value: Any) -> float:
    """A float32 column's value as the shortest decimal that reads back to the same float32."""
    return float(str(np.float32(value)))


def image_file_name(index: int) -> str:
    """DonkeyCar's `Tub._image_file_name(index, "cam/image_array")`: '_'.join([index, key with '_' for '/', '.jpg'])."""
    return f"{index}_{IMAGE_KEY.replace('/', '_')}_.jpg"


def session_full_id(date_yymmdd: str, number: int) -> str:
    """DonkeyCar's session id (`Manifest.create_new_session_id`): date, underscore, number from 0."""
    return f"{date_yymmdd}_{number}"


def catalog_name(number: int) -> str:
    return f"catalog_{number}.catalog"


def catalog_manifest_name(number: int) -> str:
    return f"catalog_{number}.catalog_manifest"


def catalog_line(record: dict[str, Any]) -> str:
    """One catalog line, as DonkeyCar's `Catalog.write_record` writes it."""
    return json.dumps(record, allow_nan=False, sort_keys=True) + "\n"


def catalog_manifest_text(number: int, created_at: float, start_index: int, line_lengths: list[int]) -> str:
    """A catalog's `.catalog_manifest` (`CatalogMetadata`): its line lengths let DonkeyCar seek a record."""
    contents = {
        "path": catalog_manifest_name(number),  # DonkeyCar stores the manifest's own name here
        "created_at": created_at,
        "start_index": start_index,
        "line_lengths": line_lengths,
    }
    return json.dumps(contents, allow_nan=False, sort_keys=True) + "\n"


def manifest_text(
    metadata: dict[str, str],
    created_at: float,
    session_ids: list[str],
    catalogs: list[str],
    lines: int,
    max_len: int,
    deleted: list[int],
) -> str:
    """manifest.json as DonkeyCar's `Manifest` leaves it after `close()` (unsorted keys, in its order)."""
    sessions: dict[str, Any] = {}
    if session_ids:
        sessions = {"all_full_ids": session_ids, "last_id": len(session_ids) - 1, "last_full_id": session_ids[-1]}
    manifest_metadata: dict[str, Any] = {"created_at": created_at}
    if sessions:
        manifest_metadata["sessions"] = sessions
    catalog_metadata = {"paths": catalogs, "current_index": lines, "max_len": max_len, "deleted_indexes": deleted}
    rows = (INPUTS, TYPES, metadata, manifest_metadata, catalog_metadata)
    return "".join(json.dumps(row) + "\n" for row in rows)


def frame_plan(gate: np.ndarray, segment: np.ndarray, gated_only: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(kept frames, starts a session, follows on from the previous kept frame) for one car of one episode.

    A session starts at the first kept frame and wherever the segment changes; a frame
    follows on only if it is the next frame of the same segment (else a break goes before it).
    """
    kept = np.flatnonzero(gate) if gated_only else np.arange(len(gate))
    starts = np.ones(len(kept), dtype=bool)
    starts[1:] = segment[kept[1:]] != segment[kept[:-1]]
    follows = np.zeros(len(kept), dtype=bool)
    follows[1:] = (np.diff(kept) == 1) & ~starts[1:]
    return kept, starts, follows


def encode_jpeg(rgb: np.ndarray, quality: int) -> bytes:
    """JPEG bytes of an RGB uint8 frame (cv2 wants BGR)."""
    ok, buffer = cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [int(cv2.IMWRITE_JPEG_QUALITY), quality])
    if not ok:
        raise ValueError(f"cv2 could not encode a {rgb.shape} frame as JPEG")
    return bytes(buffer)


class _TubWriter:
    """One tub being written: its catalogs, index and sessions (a shell around the line formats above)."""

    def __init__(self, folder: Path, max_len: int, session_date: str, frame_ms: int) -> None:
        self.folder = folder
        (folder / IMAGES_DIRNAME).mkdir(parents=True)
        self.max_len = max_len
        self.session_date = session_date
        self.frame_ms = frame_ms
        self.created_at = time.time()
        self.index = 0  # the next line's _index, as Manifest.current_index
        self.catalogs: list[str] = []
        self.deleted: list[int] = []
        self.session_ids: list[str] = []
        self.image_sizes: list[str] = []
        self._file: IO[str] | None = None
        self._catalog_created = 0.0
        self._catalog_start = 0
        self._lengths: list[int] = []
        self._last: dict[str, Any] | None = None
        self._session_ms = 0
        self._session_t0_s = 0.0

    def start_session(self, first_time_s: float, base_ms: int) -> None:
        after_last = self._last["_timestamp_ms"] + self.frame_ms if self._last is not None else base_ms
        self._session_ms = max(base_ms, after_last)
        self._session_t0_s = first_time_s
        self.session_ids.append(session_full_id(self.session_date, len(self.session_ids)))

    def add_frame(self, fields: dict[str, Any], jpeg: bytes, time_s: float, image_hw: str) -> None:
        name = image_file_name(self.index)
        (self.folder / IMAGES_DIRNAME / name).write_bytes(jpeg)
        if image_hw not in self.image_sizes:
            self.image_sizes.append(image_hw)
        record = {IMAGE_KEY: name, **fields}
        record["_index"] = self.index
        record["_session_id"] = self.session_ids[-1]
        record["_timestamp_ms"] = self._session_ms + int(round((time_s - self._session_t0_s) * 1000.0))
        self._write_line(record)
        self._last = record

    def add_break(self) -> None:
        """A deleted placeholder line, so DonkeyCar sees a gap in _index (nothing before the first record)."""
        if self._last is None:
            return
        self.deleted.append(self.index)
        self._write_line({**self._last, "_index": self.index, EMPTY_KEY: True})

    @property
    def records(self) -> int:
        return self.index - len(self.deleted)

    def _write_line(self, record: dict[str, Any]) -> None:
        # Manifest.write_record: a new catalog once the current one holds max_len lines.
        if self._file is None or (self.index > 0 and self.index % self.max_len == 0):
            self._close_catalog()
            self._catalog_created = time.time()
            self._catalog_start = self.index
            self.catalogs.append(catalog_name(len(self.catalogs)))
            self._file = open(self.folder / self.catalogs[-1], "w", encoding="ascii", newline="\n")
        line = catalog_line(record)
        self._file.write(line)
        self._lengths.append(len(line))  # characters; json.dumps escapes to ASCII, so bytes too
        self.index += 1

    def _close_catalog(self) -> None:
        if self._file is None:
            return
        self._file.close()
        self._file = None
        number = len(self.catalogs) - 1
        text = catalog_manifest_text(number, self._catalog_created, self._catalog_start, self._lengths)
        (self.folder / catalog_manifest_name(number)).write_text(text, encoding="ascii")
        self._lengths = []

    def finish(self, metadata: dict[str, str]) -> None:
        self._close_catalog()
        metadata = {**metadata, "rc_image_hw": ",".join(self.image_sizes)}
        text = manifest_text(
            metadata, self.created_at, self.session_ids, self.catalogs, self.index, self.max_len, self.deleted
        )
        (self.folder / MANIFEST_NAME).write_text(text, encoding="ascii")

    def abandon(self) -> None:
        if self._file is not None:
            self._file.close()


def export_tub(
    dataset_dir: StrPath,
    out_dir: StrPath,
    *,
    gated_only: bool = False,
    jpeg_quality: int = 95,
    progress: Callable[[str], object] | None = None,
    records_per_catalog: int = CATALOG_MAX_LEN,
) -> TubExport:
    """Write every complete episode of `dataset_dir` as DonkeyCar tubs OUT/car0, OUT/car1, ...

    gated_only: keep only frames recorded with the button held (gate True); by default
    every frame goes in and `rc/gate` tells them apart (DonkeyCar's TRAIN_FILTER can use it).
    jpeg_quality: cv2's JPEG quality, 1-100. progress(name) is called before each episode file.
    records_per_catalog: lines per catalog file (DonkeyCar's default 1000).
    The tubs are built in a temporary sibling of `out_dir` and renamed into place at the
    end: a failed or killed export leaves no tub behind. `out_dir` must not exist or be
    empty (ConfigError otherwise); a folder that is not a dataset raises DatasetError.
    """
    started = time.perf_counter()
    root, out = Path(dataset_dir), Path(out_dir)
    if not 1 <= int(jpeg_quality) <= 100:
        raise ConfigError(f"jpeg_quality must be 1 to 100, got {jpeg_quality}")
    if int(records_per_catalog) < 1:
        raise ConfigError(f"records_per_catalog must be at least 1, got {records_per_catalog}")
    meta, indices = dataset_contents(root)
    writers: dict[int, _TubWriter] = {}
    with staged_folder(out, "tubs") as tmp:
        try:
            num_cars = _write_episodes(
                root, meta, indices, tmp, writers, gated_only, int(jpeg_quality), records_per_catalog, progress
            )
            if not writers:
                raise ConfigError(
                    f"{root}: no frame has its record button held (gate), so gated_only leaves nothing; export without it"
                    if gated_only
                    else f"{root}: its episodes hold no frames; collect some first"
                )
            base = {
                "source": "rc_testbed",
                "rc_dataset": str(root.resolve()),
                "rc_schema_version": str(meta.get("schema_version")),
                "rc_frame_rate_hz": str(meta.get("frame_rate_hz", schema.FRAME_RATE_HZ)),
                "rc_gated_only": str(bool(gated_only)).lower(),
                "rc_jpeg_quality": str(int(jpeg_quality)),
                "rc_angle": "user/angle = -steering (DonkeyCar -1 is full left, rc_testbed +1 is full left)",
            }
            for car, writer in writers.items():
                writer.finish({**base, "rc_car": str(car)})
        except BaseException:
            for writer in writers.values():
                writer.abandon()
            raise
    cars = sorted(writers)
    report = TubExport(
        out_dir=out,
        tubs=tuple(out / f"car{c}" for c in cars),
        records=tuple(writers[c].records for c in cars),
        sessions=tuple(len(writers[c].session_ids) for c in cars),
        skipped_cars=tuple(c for c in range(num_cars) if c not in writers),
        bytes=folder_bytes(out),
        seconds=time.perf_counter() - started,
    )
    log.info("%s", report.summary())
    return report


def _created(meta: dict[str, Any]) -> datetime:
    """When the dataset was made (dataset.json `created`, UTC), or now if it does not say."""
    try:
        return datetime.strptime(str(meta["created"]), "%Y-%m-%dT%H:%M:%SZ").replace(tzinfo=UTC)
    except (KeyError, ValueError):
        return datetime.now(UTC)


def _write_episodes(
    root: Path,
    meta: dict[str, Any],
    indices: list[int],
    tmp: Path,
    writers: dict[int, _TubWriter],
    gated_only: bool,
    quality: int,
    max_len: int,
    progress: Callable[[str], object] | None,
) -> int:
    """Append every episode's frames to the cars' tubs in `tmp`; returns the most cars an episode holds."""
    num_cars = 0
    created = _created(meta)
    base_ms = int(created.timestamp() * 1000)
    frame_ms = int(round(1000.0 / float(meta.get("frame_rate_hz", schema.FRAME_RATE_HZ))))
    for e in indices:
        interrupts.raise_if_requested()  # a Ctrl-C a destructor swallowed: nothing is kept half-done
        path = episode_path(root, e)
        if progress is not None:
            progress(path.name)
        episode = read_episode(path)  # every column checked against its checksum
        attrs = episode["attrs"]
        mode_names = {int(code): name for name, code in dict(attrs.get("mode_codes", schema.MODE_CODES)).items()}
        num_cars = max(num_cars, len(episode["cars"]))
        for car, columns in enumerate(episode["cars"]):
            kept, starts, follows = frame_plan(columns["gate"], columns["segment"], gated_only)
            if len(kept) == 0:
                continue
            if car not in writers:
                writers[car] = _TubWriter(tmp / f"car{car}", max_len, created.strftime("%y-%m-%d"), frame_ms)
            writer = writers[car]
            h, w = columns["images"].shape[1:3]
            for f, start, follow in zip(kept.tolist(), starts.tolist(), follows.tolist()):
                if not follow:
                    writer.add_break()
                if start:
                    writer.start_session(float(columns["time_s"][f]), base_ms)
                fields = _fields(columns, f, e, str(attrs.get("plan_item", "")), mode_names)
                jpeg = encode_jpeg(columns["images"][f], quality)
                writer.add_frame(fields, jpeg, float(columns["time_s"][f]), f"{h}x{w}")
    return num_cars


def _fields(
    columns: dict[str, np.ndarray], f: int, episode: int, plan_item: str, mode_names: dict[int, str]
) -> dict[str, Any]:
    """One frame's record fields (all but the image name and DonkeyCar's private keys)."""
    code = int(columns["mode"][f])
    return {
        "user/angle": donkey_angle(columns["steering"][f]),
        "user/throttle": _f32(columns["throttle"][f]),
        "user/mode": "user",
        "rc/gate": bool(columns["gate"][f]),
        "rc/mode": code,
        "rc/mode_name": mode_names.get(code, str(code)),
        "rc/episode": int(episode),
        "rc/segment": int(columns["segment"][f]),
        "rc/frame": int(f),
        "rc/plan_item": plan_item,
        "rc/time_s": float(columns["time_s"][f]),
        "rc/speed_mps": _f32(columns["speed_mps"][f]),
        "rc/executed_angle": donkey_angle(columns["executed_steering"][f]),
        "rc/executed_throttle": _f32(columns["executed_throttle"][f]),
        "rc/pose": [_f32(v) for v in columns["pose"][f]],
        "rc/track": [_f32(v) for v in columns["track"][f]],
    }
