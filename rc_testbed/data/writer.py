"""Atomic episode writer: a killed collection leaves only complete episodes.

Layout::

    DIR/dataset.json                  dataset-level metadata (schema_version, config, seed, created)
    DIR/episodes/episode_000000.h5    one HDF5 file per episode

Every file goes through `rc_testbed.atomic` (a unique temporary in the same folder,
fsync, an atomic rename): readers see either no episode or a complete one, and a full
disk leaves no temporary behind.
"""

from __future__ import annotations

import io
import json
import re
import time
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from rc_testbed.atomic import (
    StrPath,
    ensure_free_space,
    remove_stale_temporaries,
    write_atomic,
    write_text_atomic,
)
from rc_testbed.data import schema
from rc_testbed.data.schema import DatasetError

EPISODES_DIRNAME = "episodes"
META_FILENAME = "dataset.json"
_EPISODE_RE = re.compile(r"^episode_(\d{6,})\.h5$")


def episodes_dir(dataset_dir: StrPath) -> Path:
    return Path(dataset_dir) / EPISODES_DIRNAME


def episode_path(dataset_dir: StrPath, index: int) -> Path:
    return episodes_dir(dataset_dir) / schema.episode_filename(index)


def read_meta(dataset_dir: StrPath) -> dict[str, Any]:
    """The dataset.json dict; DatasetError when it is missing or unreadable."""
    path = Path(dataset_dir) / META_FILENAME
    if not path.is_file():
        raise DatasetError(
            f"{path} not found: {dataset_dir} is not an rc_testbed dataset (run `rc-testbed collect` to create one)"
        )
    try:
        meta: dict[str, Any] = json.loads(path.read_text())
        return meta
    except (OSError, ValueError) as err:
        raise DatasetError(f"{path} is unreadable ({err}); restore it or re-run collect in a new folder") from err


def clean_temporaries(dataset_dir: StrPath) -> list[Path]:
    """Delete leftover temporaries of killed writes; returns what was removed.

    Call it only while no other process writes into this dataset (init_dataset does).
    """
    return remove_stale_temporaries(dataset_dir) + remove_stale_temporaries(episodes_dir(dataset_dir))


def init_dataset(
    dataset_dir: StrPath, meta: dict[str, Any], growable: tuple[str, ...] = ("episodes",)
) -> dict[str, Any]:
    """Create (or reopen for resume) a dataset folder; returns the stored metadata.

    meta: JSON-serialisable dict, typically {"config": {...}, "seed": int, ...}.
    The writer adds schema_version and created (UTC ISO time). Reopening an
    existing dataset refuses another schema version, or a config or seed that differs
    in anything but the `growable` top-level config keys (the error names each key),
    because mixing them would make the dataset lie about how it was made. A larger
    value of a growable key (more episodes) is stored: the dataset grows. Stale
    temporaries from a killed run are removed. Hold a `DatasetLock` around it and
    the writes that follow.
    """
    root = Path(dataset_dir)
    meta_path = root / META_FILENAME
    if meta_path.exists():
        old = read_meta(root)
        version = old.get("schema_version")
        if version != schema.SCHEMA_VERSION:
            readable = " (this rc_testbed still reads it)" if version in schema.READABLE_VERSIONS else ""
            raise DatasetError(
                f"{meta_path}: dataset has schema_version {version!r}{readable}, this rc_testbed writes "
                f"{schema.SCHEMA_VERSION}; refusing to mix them in one folder. Collect into a new folder."
            )
        if "seed" in meta and "seed" in old and _jsonable(meta["seed"]) != old["seed"]:
            raise DatasetError(
                f"{meta_path}: existing dataset was made with seed {old['seed']!r}, not {meta['seed']!r}; "
                "resume with the same seed or collect into a new folder"
            )
        if "config" in meta and "config" in old:
            new_config = _jsonable(meta["config"])
            changed = config_differences(old["config"], new_config)
            fixed = [key for key in changed if key not in growable]
            if fixed:
                listing = "; ".join(
                    f"{key}: {_lookup(old['config'], key)!r} here, {_lookup(new_config, key)!r} asked" for key in fixed
                )
                raise DatasetError(
                    f"{meta_path}: existing dataset was made with other settings ({listing}); "
                    "resume with the same settings or collect into a new folder"
                )
            grown = {
                key: new_config[key]
                for key in changed
                if isinstance(new_config.get(key), int | float) and new_config[key] > old["config"].get(key, 0)
            }
            if grown:
                # Asking for more episodes grows the dataset: the stored config says how many were asked for.
                old["config"].update(grown)
                write_text_atomic(meta_path, json.dumps(old, indent=2, sort_keys=True) + "\n")
        episodes_dir(root).mkdir(parents=True, exist_ok=True)
        clean_temporaries(root)
        return old
    if "schema_version" in meta and meta["schema_version"] != schema.SCHEMA_VERSION:
        raise DatasetError(
            f"meta asks for schema_version {meta['schema_version']!r}; this writer is {schema.SCHEMA_VERSION}"
        )
    episodes_dir(root).mkdir(parents=True, exist_ok=True)
    clean_temporaries(root)
    stored: dict[str, Any] = _jsonable(dict(meta))
    stored["schema_version"] = schema.SCHEMA_VERSION
    stored.setdefault("created", time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()))
    stored.setdefault("frame_rate_hz", schema.FRAME_RATE_HZ)
    write_text_atomic(meta_path, json.dumps(stored, indent=2, sort_keys=True) + "\n")
    return stored


def update_meta(dataset_dir: StrPath, key: str, value: Any) -> dict[str, Any]:
    """Set one top-level entry of dataset.json (atomically); "config", "seed" and the version are refused."""
    if key in ("config", "seed", "schema_version"):
        raise ValueError(f"dataset.json's {key!r} describes how the dataset was made and cannot be changed")
    root = Path(dataset_dir)
    meta = read_meta(root)
    meta[key] = _jsonable(value)
    write_text_atomic(root / META_FILENAME, json.dumps(meta, indent=2, sort_keys=True) + "\n")
    return meta


def config_differences(old: dict[str, Any], new: dict[str, Any], prefix: str = "") -> list[str]:
    """Dotted keys whose values differ between two JSON dicts (nested dicts compared key by key)."""
    keys: list[str] = []
    for key in sorted(set(old) | set(new)):
        a, b = old.get(key, _MISSING), new.get(key, _MISSING)
        if isinstance(a, dict) and isinstance(b, dict):
            keys.extend(config_differences(a, b, f"{prefix}{key}."))
        elif a != b:
            keys.append(f"{prefix}{key}")
    return keys


_MISSING = "<absent>"


def _lookup(config: dict[str, Any], dotted: str) -> Any:
    value: Any = config
    for part in dotted.split("."):
        if not isinstance(value, dict) or part not in value:
            return _MISSING
        value = value[part]
    return value


def _jsonable(value: Any) -> Any:
    """Round-trip through JSON so comparisons see what is stored (tuples -> lists)."""
    return json.loads(json.dumps(value, default=_json_default))


def _json_default(obj: object) -> Any:
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f"{type(obj).__name__} is not JSON serialisable")


def finished_episodes(dataset_dir: StrPath) -> set[int]:
    """Indices of complete episodes (by file name only: only complete ones are ever renamed in)."""
    folder = episodes_dir(dataset_dir)
    if not folder.is_dir():
        return set()
    found: set[int] = set()
    for p in folder.iterdir():
        m = _EPISODE_RE.match(p.name)
        if m:
            found.add(int(m.group(1)))
    return found


def _write_hdf5(
    target: Any, index: int, cars: list[dict[str, np.ndarray]], state: dict[str, np.ndarray], attrs: dict[str, Any]
) -> None:
    with h5py.File(target, "w") as f:
        f.attrs["schema_version"] = schema.SCHEMA_VERSION
        f.attrs["episode_index"] = int(index)
        f.attrs["num_cars"] = len(cars)
        f.attrs["num_frames"] = int(state["time_s"].shape[0])
        f.attrs["frame_rate_hz"] = schema.FRAME_RATE_HZ
        f.attrs["mode_codes"] = json.dumps(schema.MODE_CODES)
        for key, value in attrs.items():
            if key in schema.JSON_ATTRS or isinstance(value, dict | list | tuple):
                f.attrs[f"{key}_json"] = json.dumps(value, default=_json_default, sort_keys=True)
            else:
                f.attrs[key] = value
        for c, columns in enumerate(cars):
            group = f.create_group(schema.car_group(c))
            for col in schema.CAR_COLUMNS:
                data = columns[col.name]
                if col.name == "images":
                    # One chunk per frame: loading any frame range decompresses only it.
                    ds = group.create_dataset(
                        col.name,
                        data=data,
                        chunks=(1, *data.shape[1:]),
                        compression=schema.IMAGE_COMPRESSION,
                        compression_opts=schema.IMAGE_COMPRESSION_LEVEL,
                    )
                else:
                    ds = group.create_dataset(col.name, data=data)
                ds.attrs["unit"] = col.unit
                ds.attrs[schema.CHECKSUM_ATTR] = schema.column_digest(np.asarray(data, dtype=col.dtype))
                if col.name == "mode":
                    ds.attrs["mode_codes"] = json.dumps(schema.MODE_CODES)
        sgroup = f.create_group("state")
        for col in schema.STATE_COLUMNS:
            ds = sgroup.create_dataset(col.name, data=state[col.name])
            ds.attrs["unit"] = col.unit
            ds.attrs[schema.CHECKSUM_ATTR] = schema.column_digest(np.asarray(state[col.name], dtype=col.dtype))


def encode_episode(
    index: int, cars: list[dict[str, np.ndarray]], state: dict[str, np.ndarray], attrs: dict[str, Any]
) -> bytes:
    """Validate one episode and return its HDF5 file's bytes (built in memory, nothing written).

    A worker encodes (the compression is the costly part) and the process that owns the
    dataset writes the bytes with `write_episode_file`, so workers need no view of the
    dataset folder and a worker that dies leaves no file. The bytes do not depend on
    which process or machine encoded them.
    """
    if int(index) < 0:
        raise ValueError(f"episode index must be >= 0, got {index}")
    schema.validate_episode(cars, state, attrs)
    buffer = io.BytesIO()
    _write_hdf5(buffer, index, cars, state, attrs)
    return buffer.getvalue()


def write_episode_file(dataset_dir: StrPath, index: int, payload: bytes, *, overwrite: bool = False) -> Path:
    """Atomically write an episode encoded by `encode_episode`; returns its final path.

    FileExistsError if the episode exists and not `overwrite`; DiskFull (one line, no
    temporary left) when it does not fit.
    """
    final = _target(dataset_dir, index, overwrite)
    final.parent.mkdir(parents=True, exist_ok=True)
    ensure_free_space(final, len(payload) + (1 << 20))
    write_atomic(final, lambda tmp: _write_bytes(tmp, payload))
    return final


def _target(dataset_dir: StrPath, index: int, overwrite: bool) -> Path:
    """Where episode `index` goes; ValueError, DatasetError or FileExistsError when it may not be written."""
    if int(index) < 0:
        raise ValueError(f"episode index must be >= 0, got {index}")
    read_meta(dataset_dir)  # init_dataset must have run: every episode belongs to a described dataset
    final = episode_path(dataset_dir, index)
    if final.exists() and not overwrite:
        raise FileExistsError(f"{final} exists; skip it (see finished_episodes) or pass overwrite=True")
    return final


def _write_bytes(path: StrPath, payload: bytes) -> None:
    with open(path, "wb") as f:
        f.write(payload)


def write_episode(
    dataset_dir: StrPath,
    index: int,
    cars: list[dict[str, np.ndarray]],
    state: dict[str, np.ndarray],
    attrs: dict[str, Any],
    *,
    overwrite: bool = False,
) -> Path:
    """Validate and atomically write one episode (`encode_episode` then `write_episode_file`).

    cars: one dict of columns per car (schema.CAR_COLUMNS), all with the same T.
    state: scene columns (schema.STATE_COLUMNS).
    attrs: at least seed (int), plan_item (str), config (dict), fisheye (dict).
    Raises ValueError naming the offending column before anything is written,
    FileExistsError if the episode exists and not `overwrite`.
    """
    _target(dataset_dir, index, overwrite)  # refuse before the costly encoding
    return write_episode_file(dataset_dir, index, encode_episode(index, cars, state, attrs), overwrite=overwrite)
