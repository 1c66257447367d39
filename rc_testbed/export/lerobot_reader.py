"""An `export_lerobot` folder read back as the `Dataset` that `open_dataset` gives: a shared dataset comes home.

Only exports of this project are read (their meta/rc_testbed.json carries what the
HDF5 dataset knew: dataset.json and every episode's attributes). Labels and every
per-frame column come back identical; frames as the codec left them (bit-identical
from a lossless export).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rc_testbed.atomic import StrPath
from rc_testbed.data import windows
from rc_testbed.data.reader import Dataset
from rc_testbed.data.schema import DatasetError
from rc_testbed.data.view import FULL_FRAME, loading_view, prepare_frames
from rc_testbed.export.lerobot_format import (
    FEATURES,
    FPS,
    INFO,
    RC_META,
    VIDEO_KEY,
    is_lerobot_export,
    optional_imports,
)


def open_lerobot_dataset(
    root: StrPath,
    image_size: int | Sequence[int] | None = None,
    *,
    crop: Sequence[float] = FULL_FRAME,
    load_images: bool = True,
) -> Dataset:
    """An `export_lerobot` folder as the `Dataset` that `open_dataset` gives (same order and fields).

    image_size, crop: as open_dataset (crop, then a cv2.INTER_AREA resize). Every frame is
    decoded into memory (PyAV); segment_start comes from (episode, car, segment).
    """
    folder = Path(root)
    if not is_lerobot_export(folder):
        raise DatasetError(
            f"{folder} is not a LeRobot export of rc_testbed (no {INFO} and {RC_META}); make one with export_lerobot"
        )
    pa, pq, av = optional_imports()
    info = json.loads((folder / INFO).read_text())
    rc_meta = json.loads((folder / RC_META).read_text())
    missing = [key for key, _, _ in FEATURES if key not in info.get("features", {})]
    if not str(info.get("codebase_version", "")).startswith("v3") or info.get("fps") != FPS or missing:
        raise DatasetError(f"{folder}: not an rc_testbed LeRobot v3 export at {FPS} fps (missing features {missing})")
    size, crop = loading_view(image_size, crop)

    table = pa.concat_tables([pq.read_table(p) for p in sorted((folder / "data").glob("*/*.parquet"))])
    cols = {key: _numpy_column(table.column(key), names) for key, _, names in FEATURES}
    # The reader's flat order (an export is written in it; sorting guards a hand-edited one).
    order = np.lexsort((cols["source_frame_index"], cols["source_car"], cols["source_episode_index"]))
    cols = {key: values[order] for key, values in cols.items()}
    episode_id = cols["source_episode_index"].astype(np.int32)
    car = cols["source_car"].astype(np.int8)
    segment = cols["segment"].astype(np.int32)
    images = _decode_frames(pa, av, pq, folder, info, cols["index"], size, crop) if load_images else None
    chosen = sorted({int(e) for e in np.unique(episode_id)})
    attrs = {int(e): a for e, a in rc_meta.get("episode_attrs", {}).items() if int(e) in chosen}
    return Dataset(
        dataset_dir=folder,
        meta={**rc_meta.get("dataset", {}), "lerobot_export": rc_meta.get("export", {})},
        episodes=chosen,
        episode_attrs=attrs,
        images=images,
        labels=cols["action"],
        executed=cols["executed_command"],
        gate=cols["gate"].astype(bool),
        episode_id=episode_id,
        car=car,
        segment=segment,
        segment_start=windows.segment_starts(episode_id, car, segment),
        mode=cols["mode"].astype(np.uint8),
        speed_mps=cols["observation.state"][:, 0].copy(),
        pose=cols["observation.state"][:, 1:4].copy(),
        track=cols["observation.state"][:, 4:7].copy(),
        time_s=cols["time_s"].astype(np.float64),
        crop=crop,
    )


def _numpy_column(column: Any, names: tuple[str, ...] | None) -> np.ndarray:
    array = column.combine_chunks()
    if names is None:
        return np.asarray(array.to_numpy(zero_copy_only=False))
    return np.asarray(array.flatten().to_numpy(zero_copy_only=False)).reshape(-1, len(names))


def _decode_frames(
    pa: Any,
    av: Any,
    pq: Any,
    folder: Path,
    info: dict[str, Any],
    index: np.ndarray,
    size: tuple[int, ...] | None,
    crop: tuple[float, ...],
) -> np.ndarray:
    """uint8 (N, h, w, 3): the frame of each row, row i being LeRobot's global frame `index[i]`."""
    files = sorted((folder / "meta" / "episodes").glob("*/*.parquet"))
    episodes = pa.concat_tables([pq.read_table(p) for p in files]).to_pydict()
    stored = info["features"][VIDEO_KEY]["shape"]
    h, w = size if size is not None else (int(stored[0]), int(stored[1]))
    try:
        out = np.empty((len(index), h, w, 3), dtype=np.uint8)
    except MemoryError:
        raise DatasetError(
            f"{folder}: decoding its {len(index)} frames at {h}x{w} needs {len(index) * h * w * 3 / 2**30:.1f} GiB, "
            "more than this process may allocate: pass a smaller image_size, or train on the HDF5 dataset"
        ) from None
    row_of = np.empty(len(index), dtype=np.int64)
    row_of[index] = np.arange(len(index))  # global index -> row
    by_file: dict[tuple[int, int], dict[int, int]] = {}  # (chunk, file) -> {frame position in the file: row}
    for i, start in enumerate(episodes["dataset_from_index"]):
        where = (episodes[f"videos/{VIDEO_KEY}/chunk_index"][i], episodes[f"videos/{VIDEO_KEY}/file_index"][i])
        first = int(round(episodes[f"videos/{VIDEO_KEY}/from_timestamp"][i] * FPS))
        targets = by_file.setdefault(where, {})
        targets.update({first + j: int(row_of[start + j]) for j in range(episodes["length"][i])})
    for (chunk, file), targets in sorted(by_file.items()):
        path = folder / info["video_path"].format(video_key=VIDEO_KEY, chunk_index=chunk, file_index=file)
        found = 0
        with av.open(str(path)) as container:
            for frame in container.decode(video=0):
                row = targets.get(int(round(float(frame.pts * frame.time_base) * FPS)))
                if row is not None:
                    image = frame.to_ndarray(format="rgb24")
                    out[row] = image if size is None else prepare_frames(image, size, crop)
                    found += 1
        if found != len(targets):
            raise DatasetError(f"{path}: {len(targets) - found} of its {len(targets)} frames are missing; export again")
    return out
