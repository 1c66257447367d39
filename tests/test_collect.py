"""Data collection: composition, per-frame records, resume after a kill, re-rendering."""

import os
import signal
import subprocess
import sys
import time

import mujoco
import numpy as np
import pytest

from rc_testbed.collect.episode import CollectConfig
from rc_testbed.collect.plan import PLANS, get_plan, schedule
from rc_testbed.collect.runner import collect, composition
from rc_testbed.data import finished_episodes, open_dataset, read_episode
from rc_testbed.data.episodes import MAX_COLLECTION_SEED, episode_seed


def test_schedule_tracks_the_weights_at_every_prefix():
    plan = get_plan("paper")
    weights = np.array([i.weight for i in plan]) / sum(i.weight for i in plan)
    order = schedule(plan, 130)
    for n in (13, 26, 130):
        counts = np.bincount(order[:n], minlength=len(plan))
        assert np.all(np.abs(counts - weights * n) <= 1.0)
    with pytest.raises(ValueError, match="unknown plan"):
        get_plan("papr")


def test_collection_seeds_never_reach_the_evaluation_seeds():
    assert episode_seed(99, 4_999) < MAX_COLLECTION_SEED and episode_seed(99, 499, source=10) < MAX_COLLECTION_SEED
    with pytest.raises(ValueError, match="held-out evaluation seeds"):
        episode_seed(100, 0)


@pytest.fixture(scope="module")
def small_dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("collect") / "ds"
    config = CollectConfig(plan="paper", episodes=13, episode_seconds=1.6, seed=3)
    stats = collect(out, config, workers=1, progress=False)
    return out, config, stats


@pytest.mark.render
@pytest.mark.slow
def test_collected_frames_carry_every_field_and_valid_labels(small_dataset):
    out, config, stats = small_dataset
    assert stats["episodes_recorded"] == 13
    ds = open_dataset(out)
    assert ds.images.shape[1:] == (160, 160, 3)
    assert np.all(np.abs(ds.labels) <= 1.0) and np.all(np.abs(ds.executed) <= 1.0)
    items = {a["plan_item"] for a in ds.episode_attrs.values()}
    assert items <= {i.name for i in PLANS["paper"]} and len(items) >= 5
    two_car = [e for e, a in ds.episode_attrs.items() if a["num_cars"] == 2]
    assert two_car, "moving-leader sessions record both cars at once"
    # 25 Hz: consecutive frames of a car are 40 ms apart.
    first = ds.episode_id == ds.episodes[0]
    np.testing.assert_allclose(np.diff(ds.time_s[first & (ds.car == 0)]), 0.04, atol=1e-9)
    # Images are real renders: the track is visible, the corners outside the lens circle black.
    assert ds.images[:, 80, 80].mean() > 30 and ds.images[:, 0, 0].max() == 0
    shares = composition(ds)
    assert set(shares) == {"overtake", "recovery", "laps"}
    assert sum(shares.values()) == pytest.approx(1.0)


@pytest.mark.render
@pytest.mark.slow
def test_stored_simulator_state_re_renders_the_same_frame(tmp_path):
    # The nominal world: a randomised episode's light, floor and camera mount differ from it.
    out = tmp_path / "ds"
    collect(
        out,
        CollectConfig(plan="laps", episodes=1, episode_seconds=1.6, seed=3, randomization=False),
        workers=1,
        progress=False,
    )
    from rc_testbed.fisheye import FisheyeRenderer
    from rc_testbed.world.scene import SceneConfig, build_model
    from rc_testbed.world.track import TrackConfig

    episode = read_episode(out / "episodes" / "episode_000000.h5")
    scene = episode["attrs"]["config"]["scene"]
    model = build_model(SceneConfig(n_cars=scene["n_cars"], track=TrackConfig(**scene["track"])))
    data = mujoco.MjData(model)
    k = 20
    data.qpos[:] = episode["state"]["qpos"][k]
    data.qvel[:] = episode["state"]["qvel"][k]
    mujoco.mj_forward(model, data)
    with FisheyeRenderer(model, ["car0/fisheye"]) as camera:
        image = camera.render(data)[0]
    stored = episode["cars"][0]["images"][k]
    assert np.abs(image.astype(int) - stored.astype(int)).mean() < 1.0


@pytest.mark.render
@pytest.mark.slow
def test_killed_collection_keeps_finished_episodes_and_resumes(tmp_path):
    out = tmp_path / "ds"
    cmd = [
        sys.executable,
        "-m",
        "rc_testbed",
        "collect",
        "--out",
        str(out),
        "--episodes",
        "4",
        # Long enough that the kill lands before the last one ends (rendering ~6 s of sim takes seconds).
        "--episode-seconds",
        "6",
        "--seed",
        "5",
        "--no-progress",
        "--plan",
        "laps",
    ]
    process = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while time.time() < deadline and not ((out / "episodes").exists() and finished_episodes(out)):
        time.sleep(0.02)
    os.kill(process.pid, signal.SIGKILL)
    process.wait()
    done = finished_episodes(out)
    assert 1 <= len(done) < 4
    # Only complete episodes: every file on disk reads back.
    for index in done:
        read_episode(out / "episodes" / f"episode_{index:06d}.h5")
    before = {i: (out / "episodes" / f"episode_{i:06d}.h5").stat().st_mtime for i in done}
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    assert finished_episodes(out) == {0, 1, 2, 3}
    # Finished episodes were not recorded again.
    for index, mtime in before.items():
        assert (out / "episodes" / f"episode_{index:06d}.h5").stat().st_mtime == mtime


def test_a_setting_added_later_leaves_older_datasets_resumable(tmp_path):
    from rc_testbed.collect.episode import LATER_SETTINGS, CollectConfig
    from rc_testbed.config import from_dict

    stored = CollectConfig().to_dict()
    assert not set(LATER_SETTINGS) & set(stored)  # dataset.json looks as it did before those settings
    assert from_dict(CollectConfig, stored) == CollectConfig()
    assert CollectConfig(track_randomization=True).to_dict()["track_randomization"] is True
