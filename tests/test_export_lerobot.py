"""LeRobot v3 export: the layout LeRobot reads, the frames it holds, and the way back to a Dataset."""

import json
import os
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

pa = pytest.importorskip("pyarrow")
pq = pytest.importorskip("pyarrow.parquet")
pytest.importorskip("av")

from rc_testbed.data import DatasetError, init_dataset, open_dataset, write_episode  # noqa: E402
from rc_testbed.data.synthetic import make_synthetic_dataset, synthetic_episode  # noqa: E402
from rc_testbed.errors import ConfigError  # noqa: E402
from rc_testbed.export.lerobot import (  # noqa: E402
    VIDEO_KEY,
    FileLimits,
    export_lerobot,
    feature_stats,
    is_lerobot_export,
    open_lerobot_dataset,
    select_frames,
)

REPO = Path(__file__).resolve().parent.parent
FIELDS = ("labels", "executed", "gate", "episode_id", "car", "segment", "segment_start", "mode")
FIELDS += ("speed_mps", "pose", "track", "time_s")
SMALL_FILES = FileLimits(chunks_size=2, data_files_size_in_mb=0.004, video_files_size_in_mb=0.004)  # ~4 kB


@pytest.fixture(scope="module")
def source(tmp_path_factory):
    return make_synthetic_dataset(tmp_path_factory.mktemp("src") / "ds", episodes=3, frames=50, image_size=32, seed=0)


@pytest.fixture(scope="module")
def export(source, tmp_path_factory):
    out = tmp_path_factory.mktemp("out") / "lerobot"
    return export_lerobot(source, out)


def smooth_dataset(root, episodes=2, frames=40, size=32, seed=1):
    """The synthetic dataset with blurred frames, closer to renders than its pixel noise."""
    init_dataset(root, {"config": {"synthetic": True, "smooth": True}, "seed": seed})
    rng = np.random.default_rng(seed)
    for e in range(episodes):
        cars, state, attrs = synthetic_episode(rng, e, frames, size)
        for car in cars:
            car["images"] = np.stack([cv2.GaussianBlur(im, (11, 11), 3.0) for im in car["images"]])
        write_episode(root, e, cars, state, attrs)
    return root


def table(out, folder="data"):
    return pa.concat_tables([pq.read_table(p) for p in sorted((Path(out) / folder).glob("*/*.parquet"))])


def episodes_meta(out):
    return table(out, "meta/episodes").to_pydict()


def column(t, key):
    values = t.column(key).combine_chunks()
    if pa.types.is_fixed_size_list(values.type):
        return values.flatten().to_numpy().reshape(len(values), -1)
    return values.to_numpy(zero_copy_only=False)


def test_layout_and_info_are_lerobot_v3(export):
    out = export.out_dir
    for name in ("meta/info.json", "meta/stats.json", "meta/tasks.parquet", "meta/episodes/chunk-000/file-000.parquet"):
        assert (out / name).is_file(), name
    assert (out / "data/chunk-000/file-000.parquet").is_file()
    assert (out / f"videos/{VIDEO_KEY}/chunk-000/file-000.mp4").is_file()
    info = json.loads((out / "meta/info.json").read_text())
    assert info["codebase_version"] == "v3.0" and info["fps"] == 25
    assert info["total_episodes"] == export.episodes == 6  # 3 episodes x 2 cars
    assert info["total_frames"] == export.frames == 300 and info["total_tasks"] == 3
    assert info["splits"] == {"train": "0:6"} and info["chunks_size"] == 1000
    assert info["data_files_size_in_mb"] == 100 and info["video_files_size_in_mb"] == 200
    assert info["data_path"] == "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
    assert info["video_path"] == "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
    features = info["features"]
    assert features[VIDEO_KEY]["dtype"] == "video" and features[VIDEO_KEY]["shape"] == [32, 32, 3]
    assert features[VIDEO_KEY]["names"] == ["height", "width", "channels"]
    assert features[VIDEO_KEY]["info"]["video.codec"] == "av1" and features[VIDEO_KEY]["info"]["video.fps"] == 25
    assert features["action"] == {"dtype": "float32", "shape": [2], "names": ["steering", "throttle"]}
    assert features["observation.state"]["shape"] == [7] and features["observation.state"]["names"][0] == "speed_mps"
    scalars = ("timestamp", "frame_index", "episode_index", "index", "task_index", "gate", "mode", "segment")
    assert all(features[key]["shape"] == [1] for key in scalars)
    assert set(info) == {
        "codebase_version", "robot_type", "total_episodes", "total_frames", "total_tasks", "chunks_size",
        "data_files_size_in_mb", "video_files_size_in_mb", "fps", "splits", "data_path", "video_path", "features",
    }  # fmt: skip
    # The Parquet columns are the features but the video, in their order, scalars plain and vectors fixed-size.
    schema = pq.read_schema(out / "data/chunk-000/file-000.parquet")
    assert schema.names == [k for k in features if k != VIDEO_KEY]
    assert schema.field("action").type == pa.list_(pa.float32(), 2) and schema.field("gate").type == pa.bool_()
    tasks = pq.read_table(out / "meta/tasks.parquet")
    assert json.loads(tasks.schema.metadata[b"pandas"])["index_columns"] == ["__index_level_0__"]
    plan_items = ["lap_solo", "overtake_straight_stationary", "recovery_oscillation"]
    assert tasks.column("__index_level_0__").to_pylist() == plan_items
    assert tasks.column("task_index").to_pylist() == [0, 1, 2]


def test_rows_per_episode_equal_the_hdf5_frames(source, export):
    ds = open_dataset(source, load_images=False)
    meta = episodes_meta(export.out_dir)
    rows = table(export.out_dir)
    lengths = [int(((ds.episode_id == e) & (ds.car == c)).sum()) for e in ds.episodes for c in (0, 1)]
    assert meta["length"] == lengths and meta["episode_index"] == list(range(6))
    assert meta["dataset_from_index"] == list(np.cumsum([0, *lengths[:-1]]))
    assert meta["dataset_to_index"] == list(np.cumsum(lengths))
    # Episodes follow each other in one video file: from/to timestamps in frames / fps.
    assert meta[f"videos/{VIDEO_KEY}/from_timestamp"] == pytest.approx(np.array(meta["dataset_from_index"]) / 25)
    assert meta[f"videos/{VIDEO_KEY}/to_timestamp"] == pytest.approx(np.array(meta["dataset_to_index"]) / 25)
    assert meta["tasks"] == [[ds.episode_attrs[e]["plan_item"]] for e in ds.episodes for _ in (0, 1)]
    episode = column(rows, "episode_index")
    assert np.bincount(episode).tolist() == lengths
    assert column(rows, "index").tolist() == list(range(300))
    frame = column(rows, "frame_index")
    assert frame.tolist() == [f for n in lengths for f in range(n)]
    assert np.array_equal(column(rows, "timestamp"), (frame / 25).astype(np.float32))  # LeRobot's spacing
    assert np.array_equal(column(rows, "time_s"), ds.time_s)  # the simulation's own time, kept
    assert np.array_equal(column(rows, "action"), ds.labels)


def test_select_frames_keeps_gated_frames_their_context_and_splits_at_gaps():
    gate = np.array([0, 0, 1, 1, 0, 1, 0, 0, 1, 0], dtype=bool)
    segment = np.array([0, 0, 0, 0, 0, 1, 1, 1, 1, 1])
    rows, seg = select_frames(gate, segment, gated_only=False)
    assert rows.tolist() == list(range(10)) and seg.tolist() == segment.tolist()
    rows, seg = select_frames(gate, segment, gated_only=True)
    assert rows.tolist() == [2, 3, 5, 8]
    assert seg.tolist() == [0, 0, 1, 2]  # 5 starts source segment 1; the gap 6-7 splits it before 8
    rows, seg = select_frames(gate, segment, gated_only=True, context=2)
    # 0, 1 come before 2; 4 and 3 come before 5 but in another segment; 6, 7 come before 8.
    assert rows.tolist() == [0, 1, 2, 3, 5, 6, 7, 8]
    assert seg.tolist() == [0, 0, 0, 0, 1, 1, 1, 1]


def test_gated_export_holds_gated_frames_and_context_only(source, tmp_path):
    context = 2
    export_lerobot(source, tmp_path / "gated", gated_only=True, context=context)
    full = open_dataset(source, load_images=False)
    back = open_lerobot_dataset(tmp_path / "gated", load_images=False)
    rows = table(tmp_path / "gated")
    source_episode, source_car = column(rows, "source_episode_index"), column(rows, "source_car")
    for e in full.episodes:
        for c in (0, 1):
            mine = (full.episode_id == e) & (full.car == c)
            gate, segment = full.gate[mine], full.segment[mine]
            kept = column(rows, "source_frame_index")[(source_episode == e) & (source_car == c)]
            gated = np.flatnonzero(gate)
            before = {i - k for i in gated for k in range(1, context + 1) if i >= k and segment[i - k] == segment[i]}
            assert kept.tolist() == sorted(set(gated) | before)
            exported = (back.episode_id == e) & (back.car == c)
            assert np.array_equal(back.gate[exported], gate[kept])  # context frames stay ungated
            assert np.array_equal(back.labels[exported], full.labels[mine][kept])
    # A window never spans a gap: inside an exported segment the source frames are consecutive.
    frames = column(rows, "source_frame_index")
    same = back.segment_start[1:] == back.segment_start[:-1]
    assert np.all(np.diff(frames)[same] == 1)
    assert back.gate.sum() == full.gate.sum()


def test_stats_match_numpy_on_the_exported_columns(source, export):
    stats = json.loads((export.out_dir / "meta/stats.json").read_text())
    rows = table(export.out_dir)
    for key in ("action", "observation.state", "executed_command", "time_s", "frame_index"):
        values = column(rows, key).astype(np.float64).reshape(300, -1)
        assert stats[key]["mean"] == pytest.approx(values.mean(axis=0), rel=1e-6, abs=1e-9), key
        assert stats[key]["std"] == pytest.approx(values.std(axis=0), rel=1e-5, abs=1e-9), key
        assert stats[key]["min"] == pytest.approx(values.min(axis=0)), key
        assert stats[key]["max"] == pytest.approx(values.max(axis=0)), key
        assert stats[key]["count"] == [300]
    images = open_dataset(source).images  # 50 frames per episode: LeRobot samples all of them
    image = stats[VIDEO_KEY]
    assert np.shape(image["mean"]) == (3, 1, 1) and image["count"] == [300]
    assert np.ravel(image["mean"]) == pytest.approx(images.reshape(-1, 3).mean(axis=0) / 255, rel=1e-6)
    assert np.ravel(image["std"]) == pytest.approx(images.reshape(-1, 3).std(axis=0) / 255, rel=1e-5)
    assert np.ravel(image["max"]) == pytest.approx(images.reshape(-1, 3).max(axis=0) / 255)
    # Per-episode stats columns, flattened as LeRobot writes them.
    meta = episodes_meta(export.out_dir)
    first = column(rows, "action")[:50].astype(np.float64)
    assert meta["stats/action/mean"][0] == pytest.approx(first.mean(axis=0), rel=1e-6)
    assert np.shape(meta[f"stats/{VIDEO_KEY}/q50"][0]) == (3, 1, 1)
    assert meta["stats/action/count"][0] == [50]


def test_histogram_quantiles_lie_between_the_order_statistics_they_estimate():
    values = np.random.default_rng(0).normal(0.0, 1.0, (2000, 2))
    stats, ordered = feature_stats(values), np.sort(values, axis=0)
    width = (values.max(axis=0) - values.min(axis=0)) / 5000  # one histogram bin
    for key, q in (("q01", 0.01), ("q10", 0.1), ("q50", 0.5), ("q90", 0.9), ("q99", 0.99)):
        k = int(q * len(values))  # the estimate falls between the k-th and (k+1)-th smallest values
        assert np.all((ordered[k - 1] - width <= stats[key]) & (stats[key] <= ordered[k] + width)), key
    one = feature_stats(np.array([3.0]))
    assert one["q50"].tolist() == [3.0] and one["std"].tolist() == [0.0] and one["count"].tolist() == [1]


def test_export_reads_back_as_the_hdf5_dataset(tmp_path):
    source = smooth_dataset(tmp_path / "ds")
    export_lerobot(source, tmp_path / "out")
    want, got = open_dataset(source), open_lerobot_dataset(tmp_path / "out")
    for name in FIELDS:
        a, b = getattr(want, name), getattr(got, name)
        assert a.dtype == b.dtype and np.array_equal(a, b), name
    assert got.episodes == want.episodes and got.meta["config"] == want.meta["config"]
    assert got.episode_attrs[1]["plan_item"] == want.episode_attrs[1]["plan_item"]
    assert got.images.shape == want.images.shape and got.images.dtype == np.uint8
    mae = np.abs(got.images.astype(np.int16) - want.images).mean()
    assert mae < 2.0, f"mean absolute error {mae:.2f} levels"
    small = open_lerobot_dataset(tmp_path / "out", image_size=16, crop=(0.0, 1.0, 0.25, 0.75))
    assert small.images.shape == (want.num_frames, 16, 16, 3) and small.crop == (0.0, 1.0, 0.25, 0.75)
    assert np.array_equal(small.windows(3, 1), want.windows(3, 1))


def test_lossless_export_decodes_bit_identical(source, tmp_path):
    report = export_lerobot(source, tmp_path / "out", lossless=True)
    assert report.codec == "libx264rgb rgb24"
    assert np.array_equal(open_lerobot_dataset(tmp_path / "out").images, open_dataset(source).images)


def test_size_limits_start_new_files_and_chunks(source, tmp_path):
    export_lerobot(source, tmp_path / "out", lossless=True, limits=SMALL_FILES)
    out = tmp_path / "out"
    data_files = sorted(p.relative_to(out).as_posix() for p in (out / "data").glob("*/*.parquet"))
    video_files = sorted((out / "videos" / VIDEO_KEY).glob("*/*.mp4"))
    assert len(data_files) > 2 and "data/chunk-001/file-000.parquet" in data_files  # 2 files per chunk
    assert len(video_files) > 2
    meta = episodes_meta(out)
    for i in range(len(meta["episode_index"])):  # every episode's rows lie in the file it names
        name = f"data/chunk-{meta['data/chunk_index'][i]:03d}/file-{meta['data/file_index'][i]:03d}.parquet"
        assert i in set(column(pq.read_table(out / name), "episode_index").tolist())
    assert meta[f"videos/{VIDEO_KEY}/from_timestamp"][0] == 0.0
    assert json.loads((out / "meta/info.json").read_text())["video_files_size_in_mb"] == 0.004
    assert np.array_equal(open_lerobot_dataset(out).images, open_dataset(source).images)


def test_training_runs_on_an_export(export):
    from rc_testbed.policy import PolicyConfig, TrainConfig
    from rc_testbed.policy.train import train

    policy = PolicyConfig(arch="cnn2d", n_frames=1, input_size=64, widths=(6, 8, 8, 8, 8), hidden=16, crop=(0, 1, 0, 1))
    out = export.out_dir.parent / "train"
    config = TrainConfig(policy=policy, epochs=1, batch_size=32)
    metrics = train(config, export.out_dir, out, device="cpu", verbose=False)
    assert np.isfinite(metrics["history"]["train_loss"][0]) and metrics["val_windows"] > 0


def test_is_lerobot_export_tells_exports_apart(source, export):
    assert is_lerobot_export(export.out_dir)
    assert not is_lerobot_export(source) and not is_lerobot_export(export.out_dir / "meta")
    with pytest.raises(DatasetError, match="not a LeRobot export"):
        open_lerobot_dataset(source)


def test_bad_inputs_get_one_line_errors(source, tmp_path):
    (tmp_path / "empty").mkdir()
    with pytest.raises(DatasetError, match="not an rc_testbed dataset"):
        export_lerobot(tmp_path / "empty", tmp_path / "a")
    with pytest.raises(DatasetError, match="does not exist"):
        export_lerobot(tmp_path / "missing", tmp_path / "a")
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x").write_text("x")
    with pytest.raises(ConfigError, match="not empty: choose a new --out folder"):
        export_lerobot(source, tmp_path / "full")
    (tmp_path / "file").write_text("x")
    with pytest.raises(ConfigError, match="is a file"):
        export_lerobot(source, tmp_path / "file")
    with pytest.raises(ConfigError, match="gated_only"):
        export_lerobot(source, tmp_path / "a", context=3)
    with pytest.raises(ConfigError, match="0 or more"):
        export_lerobot(source, tmp_path / "a", gated_only=True, context=-1)
    for err in (DatasetError, ConfigError):
        assert "\n" not in str(err)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["empty", "file", "full"]  # nothing written


def test_an_empty_existing_out_folder_is_used(source, tmp_path):
    (tmp_path / "out").mkdir()
    export_lerobot(source, tmp_path / "out", gated_only=True)
    assert is_lerobot_export(tmp_path / "out")


def test_missing_dependencies_say_how_to_install(source, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "av", None)  # import av now raises ImportError
    with pytest.raises(ConfigError, match=r'pip install -e "\.\[export\]"'):
        export_lerobot(source, tmp_path / "out")


def test_a_failed_export_leaves_nothing(source, tmp_path):
    def fail(name):
        if name != "episode_000000.h5":
            raise RuntimeError("disk on fire")

    with pytest.raises(RuntimeError, match="disk on fire"):
        export_lerobot(source, tmp_path / "out", progress=fail)
    assert list(tmp_path.iterdir()) == []


def test_a_killed_export_leaves_no_finished_looking_folder(source, tmp_path):
    script = (
        "import os, signal, sys\n"
        "from rc_testbed.export.lerobot import export_lerobot\n"
        "def progress(name):\n"
        "    if name == 'episode_000002.h5':\n"
        "        os.kill(os.getpid(), signal.SIGKILL)\n"
        "export_lerobot(sys.argv[1], sys.argv[2], progress=progress)\n"
    )
    run = subprocess.run([sys.executable, "-c", script, str(source), str(tmp_path / "out")], cwd=REPO, timeout=120)
    assert run.returncode == -9
    assert not (tmp_path / "out").exists()
    left = list(tmp_path.iterdir())
    assert all(p.name.startswith(".tmp-out.") and not is_lerobot_export(p) for p in left)


def _lerobot_python() -> str:
    python = os.environ.get("RC_TESTBED_LEROBOT_PYTHON")
    if not python:
        pytest.skip("set RC_TESTBED_LEROBOT_PYTHON to a Python with lerobot installed to check exports with it")
    probe = subprocess.run([python, "-c", "import lerobot.datasets.lerobot_dataset"], capture_output=True, timeout=300)
    if probe.returncode != 0:
        pytest.skip(f"{python} cannot import lerobot: {(probe.stderr.decode().strip().splitlines() or ['?'])[-1]}")
    return python


@pytest.mark.slow
@pytest.mark.parametrize("lossless", [False, True])
def test_real_lerobot_loads_the_export(source, tmp_path, lossless):
    python = _lerobot_python()
    limits = SMALL_FILES if lossless else FileLimits()  # the lossless one also spans several files
    export_lerobot(source, tmp_path / "out", lossless=lossless, limits=limits)
    images = open_dataset(source).images
    np.savez(tmp_path / "expect.npz", index=np.arange(len(images)), images=images)
    command = [python, str(REPO / "tools" / "check_lerobot_export.py"), str(tmp_path / "out")]
    command += ["--expect", str(tmp_path / "expect.npz"), "--max-mae", "0" if lossless else "9"]
    env = {**os.environ, "HF_HUB_OFFLINE": "1"}
    run = subprocess.run(command, capture_output=True, text=True, timeout=600, env=env)
    assert run.returncode == 0, run.stderr[-3000:]
    assert "6 episodes, 300 frames at 25 fps" in run.stdout
    if lossless:
        assert "mean abs error 0.000 levels, max 0" in run.stdout


def test_an_av1_export_leaves_the_calling_threads_scheduling_as_it_was(source, tmp_path):
    # SVT-AV1 run as root makes the thread that starts it SCHED_FIFO 99; every process started
    # from it later inherited that (a Ray cluster's spinning agents then starved the machine).
    before = os.sched_getscheduler(0), os.sched_getparam(0)
    export_lerobot(source, tmp_path / "out")
    assert (os.sched_getscheduler(0), os.sched_getparam(0)) == before
