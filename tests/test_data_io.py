"""Episode files: round trip, atomicity, resume, damaged files, summary and CLI."""

import json
import os

import cv2
import h5py
import numpy as np
import pytest

from rc_testbed import atomic
from rc_testbed.cli import main as cli_main
from rc_testbed.data import (
    DatasetError,
    finished_episodes,
    format_summary,
    init_dataset,
    open_dataset,
    read_episode,
    schema,
    summarize,
    write_episode,
    writer,
)
from rc_testbed.data.synthetic import make_synthetic_dataset, synthetic_episode


def _episode(index=0, frames=30, size=16, seed=0):
    return synthetic_episode(np.random.default_rng(seed), index, frames, size)


@pytest.fixture
def root(tmp_path):
    init_dataset(tmp_path, {"config": {"a": 1}, "seed": 7})
    return tmp_path


def test_round_trip_every_column(root):
    cars, state, attrs = _episode(frames=30)
    path = write_episode(root, 4, cars, state, attrs)
    assert path == root / "episodes" / "episode_000004.h5"
    back = read_episode(path)
    assert len(back["cars"]) == len(cars)
    for c, columns in enumerate(cars):
        assert set(back["cars"][c]) == set(columns)
        for name, value in columns.items():
            got = back["cars"][c][name]
            assert got.dtype == value.dtype, name
            np.testing.assert_array_equal(got, value, err_msg=name)
    for name, value in state.items():
        np.testing.assert_array_equal(back["state"][name], value, err_msg=name)
    a = back["attrs"]
    assert a["schema_version"] == schema.SCHEMA_VERSION and a["episode_index"] == 4
    assert a["seed"] == attrs["seed"] and a["plan_item"] == attrs["plan_item"]
    assert a["config"] == attrs["config"] and a["fisheye"] == attrs["fisheye"]
    assert a["mode_codes"] == schema.MODE_CODES and a["num_frames"] == 30 and a["num_cars"] == 2
    # Readable without rc_testbed: plain h5py paths, gzip images chunked per frame.
    with h5py.File(path, "r") as f:
        img = f["cars/car1/images"]
        assert img.compression == "gzip" and img.chunks == (1, 16, 16, 3)
        assert json.loads(f["cars/car0/mode"].attrs["mode_codes"]) == schema.MODE_CODES


def test_open_dataset_flattens_in_order(tmp_path):
    make_synthetic_dataset(tmp_path, episodes=3, frames=25, image_size=16, seed=1)
    ds = open_dataset(tmp_path)
    assert ds.num_frames == 3 * 2 * 25 and ds.episodes == [0, 1, 2]
    assert ds.images.shape == (150, 16, 16, 3) and ds.images.dtype == np.uint8
    assert ds.labels.shape == (150, 2) and ds.labels.dtype == np.float32
    assert ds.gate.dtype == bool and ds.episode_id.dtype == np.int32 and ds.car.dtype == np.int8
    assert ds.segment_start.dtype == np.int64 and ds.mode.dtype == np.uint8
    assert ds.pose.shape == ds.track.shape == (150, 3)
    assert ds.meta["seed"] == 1 and set(ds.episode_attrs) == {0, 1, 2}
    for e in range(3):
        raw = read_episode(writer.episode_path(tmp_path, e))
        for c in range(2):
            sel = (ds.episode_id == e) & (ds.car == c)
            np.testing.assert_array_equal(ds.images[sel], raw["cars"][c]["images"])
            np.testing.assert_array_equal(ds.labels[sel, 0], raw["cars"][c]["steering"])
            np.testing.assert_array_equal(ds.labels[sel, 1], raw["cars"][c]["throttle"])
            np.testing.assert_array_equal(ds.gate[sel], raw["cars"][c]["gate"])
            np.testing.assert_array_equal(ds.time_s[sel], raw["cars"][c]["time_s"])
    # Every frame's segment start shares its episode, car and segment id.
    s = ds.segment_start
    assert (ds.episode_id[s] == ds.episode_id).all() and (ds.car[s] == ds.car).all()
    assert (ds.segment[s] == ds.segment).all()

    sub = open_dataset(tmp_path, episodes=[2, 0])
    assert sub.episodes == [0, 2] and sub.num_frames == 100
    with pytest.raises(DatasetError, match=r"\[5\]"):
        open_dataset(tmp_path, episodes=[0, 5])


def test_image_size_resizes_with_inter_area(tmp_path):
    make_synthetic_dataset(tmp_path, episodes=1, frames=10, image_size=32)
    full = open_dataset(tmp_path)
    small = open_dataset(tmp_path, image_size=16)
    assert small.images.shape == (20, 16, 16, 3)
    np.testing.assert_array_equal(small.images[7], cv2.resize(full.images[7], (16, 16), interpolation=cv2.INTER_AREA))
    assert open_dataset(tmp_path, image_size=(8, 12)).images.shape == (20, 8, 12, 3)
    assert open_dataset(tmp_path, load_images=False).images is None


def test_truncated_file_names_the_file(tmp_path):
    make_synthetic_dataset(tmp_path, episodes=2, frames=20, image_size=16)
    path = writer.episode_path(tmp_path, 1)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(DatasetError, match="episode_000001.h5") as err:
        open_dataset(tmp_path)
    assert "delete it" in str(err.value) and "collect" in str(err.value)
    with pytest.raises(DatasetError, match="episode_000001.h5"):
        read_episode(path)
    path.write_bytes(b"")  # zero-length file, as a full disk can leave
    with pytest.raises(DatasetError, match="episode_000001.h5"):
        open_dataset(tmp_path)
    assert open_dataset(tmp_path, episodes=[0]).num_frames == 40


def test_missing_column_in_file_is_named(root):
    path = write_episode(root, 0, *_episode())
    with h5py.File(path, "a") as f:
        del f["cars/car1/throttle"]
    with pytest.raises(DatasetError, match="cars/car1/throttle"):
        open_dataset(root)


def test_missing_dir_and_empty_dataset(tmp_path):
    with pytest.raises(DatasetError, match="does not exist"):
        open_dataset(tmp_path / "nope")
    with pytest.raises(DatasetError, match="dataset.json"):
        open_dataset(tmp_path)
    init_dataset(tmp_path, {"seed": 0})
    with pytest.raises(DatasetError, match="no complete episodes"):
        open_dataset(tmp_path)


def test_interrupted_write_leaves_no_partial_episode(root, monkeypatch):
    write_episode(root, 0, *_episode(0))

    def boom(path, payload):  # a crash half way through writing the temporary file
        with open(path, "wb") as f:
            f.write(payload[: len(payload) // 2])
        raise KeyboardInterrupt("killed mid-write")

    monkeypatch.setattr(writer, "_write_bytes", boom)
    with pytest.raises(KeyboardInterrupt):
        write_episode(root, 1, *_episode(1))
    monkeypatch.undo()
    assert finished_episodes(root) == {0}
    assert sorted(p.name for p in (root / "episodes").iterdir()) == ["episode_000000.h5"]
    # A kill -9 leaves its temporary behind: the reader ignores it, init_dataset removes it.
    stale = root / "episodes" / (atomic.TMP_PREFIX + "episode_000001.h5.abc123")
    stale.write_bytes(b"partial")
    assert finished_episodes(root) == {0} and open_dataset(root).episodes == [0]
    init_dataset(root, {"config": {"a": 1}, "seed": 7})  # resume
    assert not stale.exists()
    write_episode(root, 1, *_episode(1))
    assert finished_episodes(root) == {0, 1}


def test_invalid_episode_writes_nothing(root):
    cars, state, attrs = _episode()
    cars[0]["steering"] = cars[0]["steering"] * 3
    with pytest.raises(ValueError, match="'steering'"):
        write_episode(root, 0, cars, state, attrs)
    assert list((root / "episodes").iterdir()) == []


def test_existing_episode_is_not_clobbered(root):
    write_episode(root, 0, *_episode(seed=0))
    with pytest.raises(FileExistsError, match="episode_000000.h5"):
        write_episode(root, 0, *_episode(seed=1))
    write_episode(root, 0, *_episode(seed=1, frames=12), overwrite=True)
    assert read_episode(writer.episode_path(root, 0))["attrs"]["num_frames"] == 12


def test_init_dataset_refuses_other_schema_or_config(tmp_path):
    meta = init_dataset(tmp_path, {"config": {"laps": 2}, "seed": 3})
    assert meta["schema_version"] == schema.SCHEMA_VERSION and "created" in meta
    assert json.loads((tmp_path / "dataset.json").read_text()) == meta
    again = init_dataset(tmp_path, {"config": {"laps": 2}, "seed": 3})
    assert again["created"] == meta["created"]
    with pytest.raises(DatasetError, match=r"other settings \(laps: 2 here, 3 asked\)"):
        init_dataset(tmp_path, {"config": {"laps": 3}, "seed": 3})
    with pytest.raises(DatasetError, match="seed 3, not 4"):
        init_dataset(tmp_path, {"config": {"laps": 2}, "seed": 4})
    meta["schema_version"] = 999
    (tmp_path / "dataset.json").write_text(json.dumps(meta))
    with pytest.raises(DatasetError, match="schema_version 999"):
        init_dataset(tmp_path, {"config": {"laps": 2}, "seed": 3})
    with pytest.raises(DatasetError, match="schema_version"):
        open_dataset(tmp_path)


def test_write_requires_init(tmp_path):
    with pytest.raises(DatasetError, match="dataset.json"):
        write_episode(tmp_path, 0, *_episode())


def test_summary_numbers(tmp_path):
    make_synthetic_dataset(tmp_path, episodes=3, frames=50, image_size=16, seed=2)
    ds = open_dataset(tmp_path, load_images=False)
    s = summarize(tmp_path)
    assert s["frames"] == 300 and s["episodes"] == 3 and s["cars"] == 2
    assert s["duration_s"] == pytest.approx(3 * 50 / 25.0)
    assert s["car_duration_s"] == pytest.approx(300 / 25.0)
    assert s["gated_frames"] == int(ds.gate.sum())
    assert s["gated_fraction"] == pytest.approx(ds.gate.mean())
    assert sum(m["frames"] for m in s["modes"].values()) == 300
    assert sum(m["fraction"] for m in s["modes"].values()) == pytest.approx(1.0)
    lap = s["modes"]["lap"]
    assert lap["frames"] == int((ds.mode == schema.MODE_CODES["lap"]).sum())
    assert lap["gated_frames"] == int(((ds.mode == 0) & ds.gate).sum())
    assert s["plan_items"]["overtake_straight_stationary"] == {
        "episodes": 1,
        "frames": 100,
        "fraction": pytest.approx(1 / 3),
    }
    for k, name in enumerate(("steering", "throttle")):
        h = s["histograms"][name]
        assert sum(h["counts"]) == s["gated_frames"]
        np.testing.assert_array_equal(h["counts"], np.histogram(ds.labels[ds.gate, k], bins=h["edges"])[0])
    json.dumps(s)
    text = format_summary(s)
    assert "300" in text and "overtake_straight_stationary" in text and "steering" in text


def test_summary_cli(tmp_path, capsys):
    make_synthetic_dataset(tmp_path / "ds", episodes=2, frames=20, image_size=16)
    png = tmp_path / "hist.png"
    assert cli_main(["summary", str(tmp_path / "ds"), "--json", "--plot", str(png)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["frames"] == 80
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert cli_main(["summary", str(tmp_path / "missing")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("rc-testbed summary: error:") and "does not exist" in err and len(err.splitlines()) == 1


def test_synthetic_images_encode_labels(tmp_path):
    # The trainer's tests rely on this: labels are recoverable from pixels alone.
    make_synthetic_dataset(tmp_path, episodes=1, frames=40, image_size=32, seed=5)
    ds = open_dataset(tmp_path)
    column = ds.images.mean(axis=(1, 3))  # (N, W) mean brightness per column
    bar_x = column.argmax(axis=1)
    brightness = ds.images.max(axis=(1, 2, 3)).astype(float)
    assert np.corrcoef(bar_x, ds.labels[:, 0])[0, 1] > 0.99
    assert np.corrcoef(brightness, ds.labels[:, 1])[0, 1] > 0.99


def test_asking_for_more_episodes_grows_a_dataset_and_other_changes_name_their_keys(tmp_path):
    init_dataset(tmp_path, {"config": {"episodes": 6, "task": {"speed": 1.0, "lanes": 2}}, "seed": 0})
    grown = init_dataset(tmp_path, {"config": {"episodes": 8, "task": {"speed": 1.0, "lanes": 2}}, "seed": 0})
    assert grown["config"]["episodes"] == 8
    assert json.loads((tmp_path / "dataset.json").read_text())["config"]["episodes"] == 8
    # Asking for fewer than were asked before records nothing new and shrinks nothing.
    assert (
        init_dataset(tmp_path, {"config": {"episodes": 4, "task": {"speed": 1.0, "lanes": 2}}, "seed": 0})["config"][
            "episodes"
        ]
        == 8
    )
    with pytest.raises(DatasetError, match=r"task\.speed: 1\.0 here, 0\.5 asked") as err:
        init_dataset(tmp_path, {"config": {"episodes": 9, "task": {"speed": 0.5, "lanes": 2}}, "seed": 0})
    listed = str(err.value).split("other settings (")[1].split(")")[0]
    assert listed == "task.speed: 1.0 here, 0.5 asked"
    assert json.loads((tmp_path / "dataset.json").read_text())["config"]["episodes"] == 8


def test_a_second_writer_is_refused_with_the_holders_pid_and_a_dead_holder_leaves_no_lock(tmp_path):
    import subprocess
    import sys

    from rc_testbed.data.lock import DatasetBusy, DatasetLock

    with DatasetLock(tmp_path):
        with pytest.raises(DatasetBusy, match=f"being written by process {os.getpid()}"):
            DatasetLock(tmp_path).acquire()
    with DatasetLock(tmp_path):  # released on exit
        pass
    # A holder killed with SIGKILL: the kernel drops its lock.
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            (
                "import sys, time; from rc_testbed.data.lock import DatasetLock; "
                f"DatasetLock({str(tmp_path)!r}).acquire(); print('held', flush=True); time.sleep(60)"
            ),
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(DatasetBusy, match=f"process {holder.pid}"):
            DatasetLock(tmp_path).acquire()
    finally:
        holder.kill()
        holder.wait()
    DatasetLock(tmp_path).acquire().release()


def test_the_summary_counts_frames_per_driver_and_names_episodes_recorded_before_drivers_were_stored(tmp_path):
    from rc_testbed.data import format_summary, summarize
    from rc_testbed.data.summary import UNNAMED_DRIVER
    from rc_testbed.data.synthetic import make_synthetic_dataset

    root = make_synthetic_dataset(tmp_path / "ds", episodes=2, frames=20, image_size=16)
    summary = summarize(root)
    assert summary["drivers"] == {
        UNNAMED_DRIVER: {"episodes": 4, "frames": 80, "gated_frames": summary["gated_frames"]}
    }
    assert "driver (per car stream)" in format_summary(summary)
