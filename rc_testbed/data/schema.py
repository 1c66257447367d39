"""The on-disk episode schema: the single source of truth for every column.

The writer validates each episode against the tables here before it touches the
disk, the reader checks what it loads against them, and SCHEMA.md documents them
for users who read the files without rc_testbed. A column is renamed or retyped
only together with a bump of `SCHEMA_VERSION` (a silent key rename is what broke
DonkeyCar users' training).

Shapes use symbols: ``T`` frames in the episode, ``H``/``W`` image height and
width in pixels, ``nq``/``nv`` the scene's MuJoCo position and velocity sizes.
"""

from __future__ import annotations

import hashlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from rc_testbed.errors import RCTestbedError

SCHEMA_VERSION = 2
# Version 1 (rc_testbed <= 0.2.0) is version 2 without the per-column checksums:
# still read, never written.
READABLE_VERSIONS = (1, 2)
CHECKSUM_ATTR = "sha256"  # every column dataset carries the SHA-256 of its raw bytes (version 2)
FRAME_RATE_HZ = 25.0  # the paper's 80 FPS camera down-sampled to 25 Hz

# Mode codes: what the expert was doing when the frame was recorded. Codes are
# stored (not names) so the column stays uint8; the table travels with every file
# as the JSON attribute `mode_codes`, so files stay readable if codes are added.
MODE_CODES: dict[str, int] = {
    "lap": 0,  # normal lane keeping, no other car in the way
    "recovery": 1,  # OP-CAS oscillatory lane-keep assist (Algorithm 1)
    "overtake": 2,  # passing the other car in the free lane
    "follow": 3,  # driving behind the other car (the slower leader)
    "dart": 4,  # DART: noise injected into the executed command
    "dagger": 5,  # the learner drives, the expert labels
}
MODE_NAMES: dict[int, str] = {code: name for name, code in MODE_CODES.items()}

# Attributes the caller must give write_episode (the writer adds schema_version,
# episode_index, num_cars, num_frames, frame_rate_hz and mode_codes itself).
REQUIRED_ATTRS = ("seed", "plan_item", "config", "fisheye")
JSON_ATTRS = ("config", "fisheye")  # dicts, stored as JSON strings `<name>_json`
WRITER_ATTRS = ("schema_version", "episode_index", "num_cars", "num_frames", "frame_rate_hz", "mode_codes")

IMAGE_COMPRESSION = "gzip"  # see SCHEMA.md for the measurement behind this choice
IMAGE_COMPRESSION_LEVEL = 1


class DatasetError(RCTestbedError, RuntimeError):
    """A dataset on disk is missing, damaged or of another schema version."""


class ChecksumMismatch(DatasetError):
    """A column's values differ from the checksum written with them (a flipped bit, a bad copy)."""


@dataclass(frozen=True)
class Column:
    """One per-frame column.

    shape: symbolic shape, first axis always ``"T"``.
    label: the value must lie in [-1, 1] (a training target).
    finite: NaN and infinity are rejected.
    """

    name: str
    dtype: str
    shape: tuple[str | int, ...]
    unit: str
    meaning: str
    label: bool = False
    finite: bool = True


CAR_COLUMNS: tuple[Column, ...] = (
    Column(
        "images",
        "uint8",
        ("T", "H", "W", 3),
        "RGB 0-255",
        "fisheye camera frame, gzip-compressed, one chunk per frame",
        finite=False,
    ),
    Column(
        "steering",
        "float32",
        ("T",),
        "unit-free [-1, 1]",
        "label: the expert's clean intended steering command (sign as in the world's command mapping)",
        label=True,
    ),
    Column(
        "throttle",
        "float32",
        ("T",),
        "unit-free [-1, 1]",
        "label: the expert's clean intended throttle (+1 = full forward)",
        label=True,
    ),
    Column(
        "executed_steering",
        "float32",
        ("T",),
        "unit-free [-1, 1]",
        "steering actually applied (differs under DART noise or oscillation)",
    ),
    Column("executed_throttle", "float32", ("T",), "unit-free [-1, 1]", "throttle actually applied"),
    Column("gate", "bool", ("T",), "-", "record button held: the frame is a training label", finite=False),
    Column("mode", "uint8", ("T",), "code", "what the expert was doing; codes in attribute mode_codes", finite=False),
    Column(
        "segment",
        "int32",
        ("T",),
        "id",
        "contiguous run of this car's video with no reset; non-decreasing",
        finite=False,
    ),
    Column("time_s", "float64", ("T",), "s", "simulation time of the frame; increasing within a segment"),
    Column("speed_mps", "float32", ("T",), "m/s", "forward speed of the car"),
    Column("pose", "float32", ("T", 3), "m, m, rad", "x_m, y_m, yaw_rad in the world frame"),
    Column(
        "track",
        "float32",
        ("T", 3),
        "m, m, rad",
        "progress_m along the centre line, lateral_offset_m from the centre line, heading_error_rad (signs as in the track geometry)",
    ),
)

STATE_COLUMNS: tuple[Column, ...] = (
    Column(
        "qpos", "float64", ("T", "nq"), "MuJoCo units", "scene generalised positions (mjData.qpos), to re-render frames"
    ),
    Column("qvel", "float64", ("T", "nv"), "MuJoCo units", "scene generalised velocities (mjData.qvel)"),
    Column("time_s", "float64", ("T",), "s", "simulation time of the frame"),
)

CAR_COLUMN_NAMES = tuple(c.name for c in CAR_COLUMNS)
STATE_COLUMN_NAMES = tuple(c.name for c in STATE_COLUMNS)


def car_group(car: int) -> str:
    """HDF5 group path of car `car`'s columns."""
    return f"cars/car{car}"


def episode_filename(index: int) -> str:
    """File name of episode `index` inside DIR/episodes/."""
    return f"episode_{index:06d}.h5"


def _check_column(col: Column, value: object, where: str, dims: dict[str, int]) -> None:
    """Check one array against its Column; binds free symbols into `dims`."""
    if not isinstance(value, np.ndarray):
        raise ValueError(f"{where}column {col.name!r}: expected a numpy array, got {type(value).__name__}")
    if value.dtype != np.dtype(col.dtype):
        raise ValueError(
            f"{where}column {col.name!r}: dtype {value.dtype}, expected {col.dtype} "
            f"(cast with np.asarray(x, np.{col.dtype}))"
        )
    if value.ndim != len(col.shape):
        raise ValueError(f"{where}column {col.name!r}: shape {value.shape}, expected {col.shape}")
    for axis, (size, want) in enumerate(zip(value.shape, col.shape)):
        if isinstance(want, int):
            ok = size == want
        else:
            ok = dims.setdefault(want, size) == size
        if not ok:
            raise ValueError(
                f"{where}column {col.name!r}: axis {axis} has size {size}, expected {want}="
                f"{want if isinstance(want, int) else dims[want]} (shape {value.shape}, schema {col.shape})"
            )
    if col.finite and not np.all(np.isfinite(value)):
        raise ValueError(f"{where}column {col.name!r}: contains NaN or infinity")
    if col.label and value.size and (value.min() < -1.0 or value.max() > 1.0):
        raise ValueError(
            f"{where}column {col.name!r}: label outside [-1, 1] (min {value.min():.4g}, max {value.max():.4g})"
        )


def _check_names(columns: Mapping[str, Any], expected: tuple[str, ...], where: str) -> None:
    missing = [n for n in expected if n not in columns]
    extra = [n for n in columns if n not in expected]
    if missing:
        raise ValueError(f"{where}missing column(s) {missing}")
    if extra:
        raise ValueError(f"{where}unknown column(s) {extra}; the schema has {list(expected)}")


def validate_car(columns: Mapping[str, Any], dims: dict[str, int], car: int = 0) -> None:
    """Validate one car's columns against the schema; raises ValueError naming the column.

    dims: shared symbol sizes (``T``, ``H``, ``W``) so all cars must agree.
    """
    where = f"car {car}: "
    _check_names(columns, CAR_COLUMN_NAMES, where)
    for col in CAR_COLUMNS:
        _check_column(col, columns[col.name], where, dims)
    modes = np.unique(columns["mode"])
    unknown = sorted(set(modes.tolist()) - set(MODE_NAMES))
    if unknown:
        raise ValueError(f"{where}column 'mode': unknown code(s) {unknown}; known {MODE_CODES}")
    seg = columns["segment"]
    if seg.size and np.any(np.diff(seg) < 0):
        raise ValueError(f"{where}column 'segment': ids must be non-decreasing (one contiguous run per id)")
    # Frame stacks assume time moves forward inside a segment.
    same_seg = np.diff(seg) == 0
    if np.any(np.diff(columns["time_s"])[same_seg] <= 0):
        raise ValueError(f"{where}column 'time_s': not strictly increasing within a segment")


def validate_state(state: Mapping[str, Any], dims: dict[str, int]) -> None:
    """Validate the scene-level state columns; raises ValueError naming the column."""
    _check_names(state, STATE_COLUMN_NAMES, "state: ")
    for col in STATE_COLUMNS:
        _check_column(col, state[col.name], "state: ", dims)


def validate_attrs(attrs: Mapping[str, Any]) -> None:
    """Check the caller-supplied episode attributes."""
    missing = [k for k in REQUIRED_ATTRS if k not in attrs]
    if missing:
        raise ValueError(f"episode attrs: missing {missing} (required: {list(REQUIRED_ATTRS)})")
    reserved = [k for k in attrs if k in WRITER_ATTRS or str(k).endswith("_json")]
    if reserved:
        raise ValueError(f"episode attrs: {reserved} are set by the writer; do not pass them")
    for key in JSON_ATTRS:
        if not isinstance(attrs[key], dict):
            raise ValueError(f"episode attrs: {key!r} must be a dict (stored as JSON)")
    if not isinstance(attrs["plan_item"], str) or not attrs["plan_item"]:
        raise ValueError("episode attrs: 'plan_item' must be a non-empty string")
    for key, value in attrs.items():
        if not isinstance(value, str | int | float | bool | np.generic | dict | list | tuple):
            raise ValueError(f"episode attrs: {key!r} has type {type(value).__name__}; use str, number, dict or list")
    seed = attrs["seed"]
    if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool):
        raise ValueError(f"episode attrs: 'seed' must be an int, got {seed!r}")


def validate_episode(
    cars: Sequence[Mapping[str, Any]], state: Mapping[str, Any], attrs: Mapping[str, Any]
) -> dict[str, int]:
    """Validate a whole episode; returns the bound dims (T, H, W, nq, nv)."""
    if not cars:
        raise ValueError("episode has no cars")
    dims: dict[str, int] = {}
    for c, columns in enumerate(cars):
        validate_car(columns, dims, c)
    validate_state(state, dims)
    validate_attrs(attrs)
    if dims["T"] == 0:
        raise ValueError("episode has zero frames")
    return dims


def column_digest(values: np.ndarray) -> str:
    """SHA-256 (hex) of a column's values as stored: C order, the column's dtype, no header."""
    return hashlib.sha256(np.ascontiguousarray(values).tobytes()).hexdigest()


def check_column_digest(values: np.ndarray, expected: str | None, column: str) -> None:
    """DatasetError when a column read back does not match the checksum written with it."""
    if expected is not None and column_digest(values) != expected:
        raise ChecksumMismatch(f"column {column!r} fails its checksum")


def check_readable(version: object, where: object, what: str = "") -> None:
    """DatasetError unless `version` (a dataset's or an episode file's) is one this rc_testbed reads."""
    if version not in READABLE_VERSIONS:
        raise DatasetError(
            f"{where}: {what}schema_version {version!r}, this rc_testbed reads {list(READABLE_VERSIONS)}; "
            "use a matching rc_testbed or re-collect"
        )
