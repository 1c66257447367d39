"""DonkeyCar tub v2 export: the layout read back byte by byte against DonkeyCar's format, and
(slow) read by DonkeyCar itself, with the Python that RC_TESTBED_DONKEY_PYTHON names.

The fast tests parse the files with their own reader written from DonkeyCar's
datastore_v2.py (manifest lines, catalog line lengths and offsets), never with
rc_testbed.export, so a format slip on both sides cannot hide.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest

from rc_testbed.data import DatasetError, init_dataset, read_episode, write_episode
from rc_testbed.data.synthetic import make_synthetic_dataset, synthetic_episode
from rc_testbed.data.writer import episode_path, finished_episodes
from rc_testbed.errors import ConfigError
from rc_testbed.export.tub import donkey_angle, export_tub, frame_plan

DONKEY_PYTHON_ENV = "RC_TESTBED_DONKEY_PYTHON"
MAX_LEN = 40  # small, so 150 frames per car fill several catalogs
DONKEY_TYPES = {"float", "str", "int", "boolean", "nparray", "list", "vector", "image_array", "gray16_array"}
SESSION_ID = re.compile(r"^\d{2}-\d{2}-\d{2}_\d+$")


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_synthetic_dataset(tmp_path_factory.mktemp("tub") / "ds", episodes=3, frames=50, image_size=32, seed=3)


@pytest.fixture(scope="module")
def exported(dataset: Path, tmp_path_factory: pytest.TempPathFactory):
    return export_tub(dataset, tmp_path_factory.mktemp("tub_out") / "out", records_per_catalog=MAX_LEN)


@pytest.fixture(scope="module")
def source(dataset: Path) -> dict[int, dict[str, Any]]:
    return {e: read_episode(episode_path(dataset, e)) for e in sorted(finished_episodes(dataset))}


def read_tub(folder: Path) -> dict[str, Any]:
    """The tub as DonkeyCar's datastore_v2 defines it: manifest lines, then every catalog line by offset."""
    lines = (folder / "manifest.json").read_bytes().split(b"\n")
    assert lines[-1] == b"" and len(lines) == 6, "manifest.json: five newline-terminated JSON lines"
    inputs, types, metadata, manifest_meta, catalog_meta = (json.loads(line) for line in lines[:5])
    rows = []
    for number, name in enumerate(catalog_meta["paths"]):
        assert name == f"catalog_{number}.catalog"
        catalog_manifest = (folder / f"catalog_{number}.catalog_manifest").read_bytes()
        assert catalog_manifest.endswith(b"\n") and catalog_manifest.count(b"\n") == 1
        cm = json.loads(catalog_manifest)
        assert cm["path"] == f"catalog_{number}.catalog_manifest"
        assert cm["start_index"] == number * catalog_meta["max_len"]
        data = (folder / name).read_bytes()
        offsets = np.concatenate([[0], np.cumsum(cm["line_lengths"])])
        assert offsets[-1] == len(data), f"{name}: line_lengths must add up to the file"
        for k, (a, b) in enumerate(zip(offsets[:-1], offsets[1:])):
            line = data[a:b]
            assert line.endswith(b"\n") and b"\n" not in line[:-1], f"{name} line {k}: seek by line_lengths"
            record = json.loads(line)
            assert list(record) == sorted(record), "catalog records are written with sort_keys=True"
            rows.append(record)
    assert [r["_index"] for r in rows] == list(range(catalog_meta["current_index"]))
    deleted = set(catalog_meta["deleted_indexes"])
    return {
        "inputs": inputs,
        "types": types,
        "metadata": metadata,
        "manifest": manifest_meta,
        "catalogs": catalog_meta,
        "lines": rows,
        "records": [r for r in rows if r["_index"] not in deleted],
    }


def expected_frames(source: dict[int, dict[str, Any]], car: int, gated_only: bool = False) -> list[tuple[int, int]]:
    """(episode, frame) of every frame a car's tub should hold, in order."""
    out = []
    for e, episode in source.items():
        gate = episode["cars"][car]["gate"]
        out += [(e, int(f)) for f in range(len(gate)) if gate[f] or not gated_only]
    return out


def test_the_manifest_has_donkeycars_five_lines(exported) -> None:
    for tub in exported.tubs:
        t = read_tub(tub)
        assert t["inputs"][:4] == ["cam/image_array", "user/angle", "user/throttle", "user/mode"]
        assert t["types"][:4] == ["image_array", "float", "float", "str"]
        assert len(t["inputs"]) == len(t["types"]) and set(t["types"]) <= DONKEY_TYPES
        assert {"rc/gate", "rc/mode", "rc/episode", "rc/segment", "rc/speed_mps"} <= set(t["inputs"])
        assert all(isinstance(k, str) and isinstance(v, str) for k, v in t["metadata"].items())
        sessions = t["manifest"]["sessions"]
        assert list(sessions) == ["all_full_ids", "last_id", "last_full_id"]
        assert all(SESSION_ID.match(s) for s in sessions["all_full_ids"])
        assert sessions["last_id"] == len(sessions["all_full_ids"]) - 1
        assert sessions["last_full_id"] == sessions["all_full_ids"][-1]
        assert list(t["catalogs"]) == ["paths", "current_index", "max_len", "deleted_indexes"]
        assert t["catalogs"]["max_len"] == MAX_LEN


def test_catalogs_hold_max_len_lines_each_and_the_last_the_rest(exported) -> None:
    t = read_tub(exported.tubs[0])
    lines = t["catalogs"]["current_index"]
    assert len(t["catalogs"]["paths"]) == -(-lines // MAX_LEN) > 1
    # read_tub already checked each catalog's start_index; here every line landed in the right file
    for n in range(len(t["catalogs"]["paths"])):
        count = len(json.loads((exported.tubs[0] / f"catalog_{n}.catalog_manifest").read_text())["line_lengths"])
        assert count == min(MAX_LEN, lines - n * MAX_LEN)


def test_every_frame_is_a_record_with_the_labels_in_donkeycars_sign(exported, source) -> None:
    assert len(exported.tubs) == 2
    for car, tub in enumerate(exported.tubs):
        records = read_tub(tub)["records"]
        frames = expected_frames(source, car)
        assert [(r["rc/episode"], r["rc/frame"]) for r in records] == frames
        assert exported.records[car] == len(frames)
        for r, (e, f) in zip(records, frames):
            cols = source[e]["cars"][car]
            # float32 labels round-trip exactly: the shortest decimal of the float32 is written
            assert np.float32(r["user/angle"]) == -cols["steering"][f]
            assert np.float32(r["user/throttle"]) == cols["throttle"][f]
            assert np.float32(r["rc/executed_angle"]) == -cols["executed_steering"][f]
            assert r["user/mode"] == "user"
            assert r["rc/gate"] == bool(cols["gate"][f]) and r["rc/mode"] == int(cols["mode"][f])
            assert r["rc/segment"] == int(cols["segment"][f])
            assert r["rc/time_s"] == pytest.approx(float(cols["time_s"][f]))
            assert np.allclose(r["rc/pose"], cols["pose"][f], atol=1e-6)
        stamps = [r["_timestamp_ms"] for r in records]
        assert all(b > a for a, b in zip(stamps, stamps[1:])), "timestamps increase through the tub"


def test_one_session_per_episode_segment(exported, source) -> None:
    for car, tub in enumerate(exported.tubs):
        t = read_tub(tub)
        by_session: dict[str, set[tuple[int, int]]] = {}
        for r in t["records"]:
            by_session.setdefault(r["_session_id"], set()).add((r["rc/episode"], r["rc/segment"]))
        assert all(len(parts) == 1 for parts in by_session.values())
        segments = {(e, int(s)) for e, ep in source.items() for s in ep["cars"][car]["segment"]}
        assert len(by_session) == len(segments) == exported.sessions[car]
        assert list(by_session) == t["manifest"]["sessions"]["all_full_ids"]


def test_breaks_between_sessions_are_deleted_placeholders(exported) -> None:
    t = read_tub(exported.tubs[0])
    lines, deleted = t["lines"], set(t["catalogs"]["deleted_indexes"])
    for prev, line in zip(lines, lines[1:]):
        if line["_index"] in deleted:
            assert line["__empty__"] is True
            assert {k: v for k, v in line.items() if k not in ("_index", "__empty__")} == {
                k: v for k, v in prev.items() if k != "_index"
            }, "a placeholder repeats the record before it"
    live = t["records"]
    for a, b in zip(live, live[1:]):
        next_frame = (a["rc/episode"], a["rc/segment"], a["rc/frame"] + 1) == (
            b["rc/episode"],
            b["rc/segment"],
            b["rc/frame"],
        )
        assert (b["_index"] == a["_index"] + 1) == next_frame, "consecutive _index exactly where frames follow on"
    assert not lines[0].get("__empty__")


def test_images_are_the_frames_as_jpeg_under_donkeycars_names(exported, source) -> None:
    for car, tub in enumerate(exported.tubs):
        records = read_tub(tub)["records"]
        assert {p.name for p in (tub / "images").iterdir()} == {r["cam/image_array"] for r in records}
        for r in records:
            assert r["cam/image_array"] == f"{r['_index']}_cam_image_array_.jpg"
            bgr = cv2.imdecode(np.fromfile(tub / "images" / r["cam/image_array"], dtype=np.uint8), cv2.IMREAD_COLOR)
            rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
            frame = source[r["rc/episode"]]["cars"][car]["images"][r["rc/frame"]]
            assert rgb.shape == frame.shape
            # The synthetic frame's bright bar (its label) is where it was, about as bright; the
            # colour noise around it costs JPEG's chroma subsampling a few grey levels.
            bar = frame.mean(axis=(0, 2)) > 80
            assert bar.any() and np.argmax(rgb.mean(axis=(0, 2))) in np.flatnonzero(bar)
            assert abs(rgb[:, bar].mean() - frame[:, bar].mean()) < 4.0
            assert np.abs(rgb.astype(int) - frame).mean() < 10.0


def test_colours_keep_their_channels(tmp_path) -> None:
    root = tmp_path / "ds"
    init_dataset(root, {"config": {"synthetic": True}, "seed": 0})
    cars, state, attrs = synthetic_episode(np.random.default_rng(0), 0, 6, 16)
    cars[0]["images"][:] = 0
    cars[0]["images"][:, :, :8, 0] = 220  # red left half, blue right half (RGB as stored)
    cars[0]["images"][:, :, 8:, 2] = 220
    write_episode(root, 0, cars, state, attrs)
    tub = export_tub(root, tmp_path / "out").tubs[0]
    bgr = cv2.imread(str(tub / "images" / "0_cam_image_array_.jpg"), cv2.IMREAD_COLOR)
    assert bgr[:, :6, 2].mean() > 200 and bgr[:, :6, 0].mean() < 20, "left half red"
    assert bgr[:, 10:, 0].mean() > 200 and bgr[:, 10:, 2].mean() < 20, "right half blue"


def test_gated_only_keeps_just_the_recorded_frames(dataset, source, tmp_path) -> None:
    report = export_tub(dataset, tmp_path / "gated", gated_only=True)
    for car, tub in enumerate(report.tubs):
        records = read_tub(tub)["records"]
        frames = expected_frames(source, car, gated_only=True)
        assert [(r["rc/episode"], r["rc/frame"]) for r in records] == frames
        assert all(r["rc/gate"] for r in records) and report.records[car] == len(frames)


def test_a_car_that_never_recorded_gets_no_tub_under_gated_only(tmp_path) -> None:
    root = tmp_path / "ds"
    init_dataset(root, {"config": {"synthetic": True}, "seed": 0})
    cars, state, attrs = synthetic_episode(np.random.default_rng(0), 0, 12, 16)
    cars[1]["gate"][:] = False
    write_episode(root, 0, cars, state, attrs)
    report = export_tub(root, tmp_path / "out", gated_only=True)
    assert [p.name for p in report.tubs] == ["car0"] and report.skipped_cars == (1,)
    cars[0]["gate"][:] = False
    write_episode(root, 0, cars, state, attrs, overwrite=True)
    with pytest.raises(ConfigError, match="gated_only leaves nothing"):
        export_tub(root, tmp_path / "out2", gated_only=True)
    assert not (tmp_path / "out2").exists()


def test_the_report_counts_what_is_on_disk(exported) -> None:
    assert [p.name for p in exported.tubs] == ["car0", "car1"]
    assert exported.bytes == sum(p.stat().st_size for p in exported.out_dir.rglob("*") if p.is_file())
    assert exported.seconds > 0 and "car0 150 records" in exported.summary()


def test_a_non_empty_out_folder_is_refused_in_one_line(dataset, tmp_path) -> None:
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "keep.txt").write_text("mine")
    with pytest.raises(ConfigError, match="not empty: choose a new --out folder") as info:
        export_tub(dataset, tmp_path / "out")
    assert "\n" not in str(info.value)
    assert [p.name for p in (tmp_path / "out").iterdir()] == ["keep.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"], "nothing written beside it"


def test_an_empty_out_folder_is_used(dataset, tmp_path) -> None:
    (tmp_path / "out").mkdir()
    report = export_tub(dataset, tmp_path / "out", gated_only=True)
    assert (tmp_path / "out" / "car0" / "manifest.json").is_file() and report.tubs[0] == tmp_path / "out" / "car0"


def test_a_folder_that_is_not_a_dataset_gets_the_data_layers_error(tmp_path) -> None:
    (tmp_path / "empty").mkdir()
    for folder in (tmp_path / "empty", tmp_path / "missing"):
        with pytest.raises(DatasetError) as info:
            export_tub(folder, tmp_path / "out")
        assert "\n" not in str(info.value)
    assert not (tmp_path / "out").exists()


def test_a_failed_export_leaves_no_tub_and_no_temporary(dataset, tmp_path) -> None:
    seen: list[str] = []

    def stop_at_the_second_episode(name: str) -> None:
        seen.append(name)
        if len(seen) == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        export_tub(dataset, tmp_path / "out", progress=stop_at_the_second_episode)
    assert seen == ["episode_000000.h5", "episode_000001.h5"]
    assert list(tmp_path.iterdir()) == []


def test_bad_settings_are_refused_before_anything_is_written(dataset, tmp_path) -> None:
    with pytest.raises(ConfigError, match="jpeg_quality"):
        export_tub(dataset, tmp_path / "out", jpeg_quality=0)
    with pytest.raises(ConfigError, match="records_per_catalog"):
        export_tub(dataset, tmp_path / "out", records_per_catalog=0)
    assert list(tmp_path.iterdir()) == []


def test_positive_steering_is_left_so_donkeycars_angle_is_its_negation() -> None:
    assert donkey_angle(1.0) == -1.0 and donkey_angle(-0.25) == 0.25
    assert np.copysign(1.0, donkey_angle(0.0)) == 1.0, "no -0.0 in the catalogs"


def test_frame_plan_matches_a_brute_force_walk() -> None:
    rng = np.random.default_rng(7)
    for _ in range(200):
        n = int(rng.integers(0, 12))
        gate = rng.random(n) < 0.6
        segment = np.sort(rng.integers(0, 3, n)).astype(np.int32)
        for gated_only in (False, True):
            kept, starts, follows = frame_plan(gate, segment, gated_only)
            expect = [f for f in range(n) if gate[f] or not gated_only]
            assert kept.tolist() == expect
            for i, f in enumerate(expect):
                prev = expect[i - 1] if i else None
                assert starts[i] == (prev is None or segment[prev] != segment[f])
                assert follows[i] == (prev is not None and prev == f - 1 and segment[prev] == segment[f])


# Run by DonkeyCar's Python: reads the tubs with its own classes, as `donkey train` does
# (TubDataset -> TubRecord -> train_test_split -> TubSequence pipeline), and prints one JSON line.
DONKEY_CHECK = r"""
import json, shutil, sys, tempfile
import numpy as np
import donkeycar
from donkeycar.config import Config
from donkeycar.parts.tub_v2 import Tub
from donkeycar.pipeline.sequence import TubSequence
from donkeycar.pipeline.types import TubDataset
from donkeycar.utils import train_test_split

args = json.loads(sys.argv[1])
cfg = Config()
cfg.IMAGE_H, cfg.IMAGE_W, cfg.IMAGE_DEPTH = args["h"], args["w"], 3
result = {"donkeycar": donkeycar.__version__, "tubs": {}}
for path in args["tubs"]:
    tub = Tub(path, read_only=True)
    rows = list(tub)
    length = len(tub)
    tub.close()
    dataset = TubDataset(cfg, [path])
    records = dataset.get_records()
    train, val = train_test_split(list(records), shuffle=True, test_size=0.2)
    pipeline = TubSequence(records).build_pipeline(
        x_transform=lambda r: r.image(),
        y_transform=lambda r: (r.underlying["user/angle"], r.underlying["user/throttle"]),
    )
    shapes, ys, means = set(), [], []
    for x, y in pipeline:
        shapes.add((tuple(x.shape), str(x.dtype)))
        ys.append(y)
        means.append(float(x.mean()))
    dataset.close()
    sequences = TubDataset(cfg, [path], seq_size=3)
    seqs = sequences.get_records()
    crossing = sum(
        1 for s in seqs
        if any((b.underlying["rc/episode"], b.underlying["rc/segment"], b.underlying["rc/frame"])
               != (a.underlying["rc/episode"], a.underlying["rc/segment"], a.underlying["rc/frame"] + 1)
               for a, b in zip(s, s[1:]))
    )
    sequences.close()
    cfg.TRAIN_FILTER = lambda r: r.underlying["rc/gate"]
    filtered = TubDataset(cfg, [path])
    gated = len(filtered.get_records())
    filtered.close()
    cfg.TRAIN_FILTER = None
    # DonkeyCar carrying on with the tub: a new session and one more record through its writer.
    copy = tempfile.mkdtemp() + "/tub"
    shutil.copytree(path, copy)
    more = Tub(copy)
    record = dict(rows[-1])
    record["cam/image_array"] = np.zeros((args["h"], args["w"], 3), np.uint8)
    more.write_record(record)
    appended_session = more.manifest.session_id[1]
    more.close()
    reopened = Tub(copy, read_only=True)
    appended = [len(reopened), list(reopened)[-1]["_index"], appended_session]
    reopened.close()
    result["tubs"][path] = {
        "len": length, "iterated": len(rows), "records": len(records), "train": len(train), "val": len(val),
        "shapes": sorted(map(list, shapes)), "angles": [y[0] for y in ys], "throttles": [y[1] for y in ys],
        "image_means": means, "sequences": len(seqs), "crossing": crossing, "gated": gated,
        "sessions": sorted({r["_session_id"] for r in rows}), "appended": appended,
    }
print(json.dumps(result))
"""


def _donkey_python() -> str:
    python = os.environ.get(DONKEY_PYTHON_ENV)
    if not python:
        pytest.skip(
            f"set {DONKEY_PYTHON_ENV} to a Python with donkeycar installed (pip install donkeycar, Python 3.11)"
        )
    probe = subprocess.run([python, "-c", "import donkeycar.pipeline.types"], capture_output=True, text=True)
    if probe.returncode != 0:
        last = (probe.stderr.strip().splitlines() or ["no output"])[-1]
        pytest.skip(f"{DONKEY_PYTHON_ENV}={python} cannot import donkeycar.pipeline.types ({last})")
    return python


@pytest.mark.slow
def test_donkeycar_reads_the_tubs_as_donkey_train_does(exported, dataset, source, tmp_path) -> None:
    python = _donkey_python()
    gated = export_tub(dataset, tmp_path / "gated", gated_only=True)
    args = {"tubs": [str(p) for p in exported.tubs + gated.tubs], "h": 32, "w": 32}
    run = subprocess.run([python, "-c", DONKEY_CHECK, json.dumps(args)], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-3000:]
    result = json.loads(run.stdout.strip().splitlines()[-1])
    for car, tub in enumerate(exported.tubs):
        got = result["tubs"][str(tub)]
        frames = expected_frames(source, car)
        n = len(frames)
        assert got["len"] == got["iterated"] == got["records"] == n == exported.records[car]
        assert got["train"] + got["val"] == n
        assert got["shapes"] == [[[32, 32, 3], "uint8"]]
        steering = np.array([source[e]["cars"][car]["steering"][f] for e, f in frames])
        throttle = np.array([source[e]["cars"][car]["throttle"][f] for e, f in frames])
        np.testing.assert_allclose(got["angles"], -steering, atol=1e-7)
        np.testing.assert_allclose(got["throttles"], throttle, atol=1e-7)
        means = np.array([source[e]["cars"][car]["images"][f].mean() for e, f in frames])
        np.testing.assert_allclose(got["image_means"], means, atol=2.0)
        assert got["sequences"] > 0 and got["crossing"] == 0, "no 3-frame sequence spans a break"
        assert got["gated"] == sum(int(source[e]["cars"][car]["gate"][f]) for e, f in frames)
        assert got["sessions"] == sorted(read_tub(tub)["manifest"]["sessions"]["all_full_ids"])
        lines = read_tub(tub)["catalogs"]["current_index"]
        assert got["appended"][:2] == [n + 1, lines], "DonkeyCar's writer appends after our last line"
        assert got["appended"][2].endswith(f"_{exported.sessions[car]}")
    for car, tub in enumerate(gated.tubs):
        got = result["tubs"][str(tub)]
        n = len(expected_frames(source, car, gated_only=True))
        assert got["len"] == got["records"] == got["gated"] == n == gated.records[car]
        assert got["sequences"] > 0 and got["crossing"] == 0, "frames left out break sequences too"
