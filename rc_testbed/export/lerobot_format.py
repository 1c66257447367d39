"""The LeRobotDataset v3 layout this project writes and reads back: paths, features, the optional imports.

One place for what the exporter (export.lerobot) and the reader (export.lerobot_reader)
must agree on; the layout and every feature are described in export/lerobot.py.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from rc_testbed.atomic import StrPath
from rc_testbed.data import schema
from rc_testbed.errors import ConfigError

CODEBASE_VERSION = "v3.0"
FPS = int(schema.FRAME_RATE_HZ)
VIDEO_KEY = "observation.images.fisheye"
ROBOT_TYPE = "rc_car_1_8"
RC_META = "meta/rc_testbed.json"
INFO = "meta/info.json"
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
EPISODES_PATH = "meta/episodes/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
STATE_NAMES = ("speed_mps", "x_m", "y_m", "yaw_rad", "progress_m", "lateral_offset_m", "heading_error_rad")
ACTION_NAMES = ("steering", "throttle")
EXECUTED_NAMES = ("executed_steering", "executed_throttle")
INSTALL = 'pip install -e ".[export]"'

# (key, dtype, names) of every Parquet column, in LeRobot's order (its own five last);
# names None is a scalar of shape (1,).
FEATURES: tuple[tuple[str, str, tuple[str, ...] | None], ...] = (
    ("observation.state", "float32", STATE_NAMES),
    ("action", "float32", ACTION_NAMES),
    ("executed_command", "float32", EXECUTED_NAMES),
    ("gate", "bool", None),
    ("mode", "uint8", None),
    ("segment", "int32", None),
    ("time_s", "float64", None),
    ("source_episode_index", "int64", None),
    ("source_car", "int64", None),
    ("source_frame_index", "int64", None),
    ("timestamp", "float32", None),
    ("frame_index", "int64", None),
    ("episode_index", "int64", None),
    ("index", "int64", None),
    ("task_index", "int64", None),
)


def optional_imports() -> tuple[Any, Any, Any]:
    """(pyarrow, pyarrow.parquet, av), or one line saying how to install them."""
    try:
        import av  # noqa: PLC0415 - optional dependency (extra `export`)
        import pyarrow as pa  # noqa: PLC0415 - optional dependency (extra `export`)
        import pyarrow.parquet as pq  # noqa: PLC0415 - optional dependency (extra `export`)
    except ImportError as err:
        raise ConfigError(f"LeRobot export needs pyarrow and PyAV ({err}): {INSTALL}") from None
    return pa, pq, av


def is_lerobot_export(path: StrPath) -> bool:
    """True for a finished `export_lerobot` folder (meta/info.json and meta/rc_testbed.json)."""
    p = Path(path)
    return (p / INFO).is_file() and (p / RC_META).is_file()
