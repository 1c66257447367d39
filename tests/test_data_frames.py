"""Frames decoded on demand (rc_testbed.data.frames): the same pixels, a bounded cache, training within a memory limit."""

from __future__ import annotations

import dataclasses
import json
import resource
import subprocess
import sys

import numpy as np
import pytest

from rc_testbed.data import open_dataset
from rc_testbed.data.synthetic import make_synthetic_dataset, synthetic_episode
from rc_testbed.data.writer import init_dataset, write_episode

RC = [sys.executable, "-m", "rc_testbed"]


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    return make_synthetic_dataset(tmp_path_factory.mktemp("frames") / "ds", episodes=4, frames=40, image_size=64)


@pytest.mark.parametrize("size, crop", [(None, (0.0, 1.0, 0.0, 1.0)), (40, (0.1, 0.9, 0.0, 1.0))])
def test_streamed_frames_are_the_in_memory_frames(small, size, crop):
    kwargs = {"image_size": size, "crop": crop} if size else {}
    memory = open_dataset(small, **kwargs)
    streamed = open_dataset(small, **kwargs, image_cache_mb=0.05)
    store = streamed.images
    assert store.shape == memory.images.shape and len(store) == len(memory.images)
    rng = np.random.default_rng(0)
    stacks = rng.integers(0, len(store), (7, 3))
    np.testing.assert_array_equal(store[stacks], memory.images[stacks])
    np.testing.assert_array_equal(store[5], memory.images[5])
    np.testing.assert_array_equal(store[-1], memory.images[-1])
    np.testing.assert_array_equal(store[10:20:3], memory.images[10:20:3])
    ends = memory.windows(3)[:16]
    np.testing.assert_array_equal(streamed.stack(ends, 3), memory.stack(ends, 3))
    with pytest.raises(IndexError):
        store[len(store)]


def test_the_cache_stays_within_its_bound_and_serves_repeated_frames(small):
    streamed = open_dataset(small, image_cache_mb=0.05)  # 0.05 MiB: 4 frames of 64 x 64
    store = streamed.images
    assert store.capacity_frames == 4
    store[np.arange(20)]
    assert store.reads == 20 and store.cached_bytes <= 0.05 * 2**20
    store[np.arange(16, 20)]  # the most recent frames are still there
    assert store.reads == 20
    store[np.arange(5)]  # long evicted: read again
    assert store.reads == 25


def test_streamed_training_gives_the_same_weights(small, tmp_path):
    from rc_testbed.policy.config import TrainConfig, preset
    from rc_testbed.policy.train import train

    policy = dataclasses.replace(preset("cnn2d"), input_size=64)
    config = TrainConfig(policy=policy, epochs=1, batch_size=16, augment=False)
    a = train(config, small, tmp_path / "memory", device="cpu", verbose=False)
    b = train(config, small, tmp_path / "streamed", device="cpu", verbose=False, image_cache_mb=1)
    assert a["history"] == b["history"] and a["r2_steering"] == b["r2_steering"]


def _large_compressible_dataset(root, episodes: int, frames: int, size: int):
    """Decoded, it is `episodes * 2 * frames` frames of size x size; on disk a few MB (bars on black)."""
    init_dataset(root, {"config": {"synthetic": True, "episodes": episodes}, "seed": 0})
    rng = np.random.default_rng(0)
    cols = np.arange(size)
    for e in range(episodes):
        cars, state, attrs = synthetic_episode(rng, e, 8, 8)
        long_cars = []
        for car in cars:
            steering = np.sin(np.linspace(0, 20, frames) + e).astype(np.float32)
            bar = np.abs(cols[None, :] - (steering[:, None] + 1) / 2 * (size - 1)) <= 3
            images = np.zeros((frames, size, size, 3), np.uint8)
            images[:] = (bar * 200).astype(np.uint8)[:, None, :, None]
            columns = {k: np.resize(v, (frames, *v.shape[1:])) for k, v in car.items() if k != "images"}
            columns["images"], columns["steering"] = images, steering
            columns["segment"] = np.zeros(frames, np.int32)
            columns["time_s"] = np.arange(frames) / 25.0
            columns["gate"] = np.arange(frames) % 50 == 0  # few labels: a short epoch
            long_cars.append(columns)
        long_state = {k: np.resize(v, (frames, *v.shape[1:])) for k, v in state.items()}
        long_state["time_s"] = np.arange(frames) / 25.0
        write_episode(root, e, long_cars, long_state, attrs)
    return root


def _limit_data_segment(limit_bytes: int):
    def apply():
        resource.setrlimit(resource.RLIMIT_DATA, (limit_bytes, limit_bytes))

    return apply


@pytest.mark.slow
def test_train_streams_a_dataset_larger_than_its_memory_limit(tmp_path):
    data = _large_compressible_dataset(tmp_path / "big", episodes=10, frames=3000, size=80)
    decoded = 10 * 2 * 3000 * 80 * 80 * 3  # 1.15 GB at the cnn2d input size (80 px)
    limit = 1_000_000_000
    assert decoded > limit
    train = [*RC, "train", "--data", str(data), "--arch", "cnn2d", "--epochs", "1", "--device", "cpu"]
    train += ["--no-augment", "--batch-size", "32"]
    run = dict(capture_output=True, text=True, timeout=600, preexec_fn=_limit_data_segment(limit))
    in_memory = subprocess.run([*train, "--out", str(tmp_path / "memory")], **run)
    assert in_memory.returncode == 2, in_memory.stderr[-2000:]
    assert "--image-cache-mb" in in_memory.stderr and "Traceback" not in in_memory.stderr
    streamed = subprocess.run([*train, "--out", str(tmp_path / "streamed"), "--image-cache-mb", "64"], **run)
    assert streamed.returncode == 0, streamed.stderr[-3000:]
    metrics = json.loads((tmp_path / "streamed" / "metrics.json").read_text())
    assert metrics["epochs"] == 1 and metrics["train_windows"] > 0
