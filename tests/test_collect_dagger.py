"""DAgger rounds: a camera policy drives, the expert labels, episodes extend the dataset."""

import json

import numpy as np
import pytest

from rc_testbed.collect.dagger import DaggerConfig, PixelLearner, dagger_round
from rc_testbed.collect.episode import CollectConfig
from rc_testbed.collect.runner import collect, composition
from rc_testbed.data import DatasetError, open_dataset
from rc_testbed.data.episodes import MAX_COLLECTION_SEED, dagger_episode_index, episode_seed, is_collected
from rc_testbed.policy.checkpoint import save_checkpoint
from rc_testbed.policy.config import PolicyConfig
from rc_testbed.policy.inference import DrivingPolicy
from rc_testbed.policy.models import build

ROUND = DaggerConfig(learner="", round=2, episodes=2, beta=0.4, plan="overtake", episode_seconds=1.2)


@pytest.fixture(scope="module")
def dagger_dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("dagger")
    ds = root / "ds"
    collect(ds, CollectConfig(plan="overtake", episodes=2, episode_seconds=1.2, seed=3), progress=False)
    import torch

    torch.manual_seed(0)
    learner = root / "learner.pt"
    save_checkpoint(learner, build(PolicyConfig(arch="cnn3d")), epoch=7)  # untrained: a poor driver
    config = DaggerConfig(**{**ROUND.to_dict(), "learner": str(learner)})
    stats = dagger_round(ds, config, progress=False)
    return ds, config, stats


@pytest.mark.render
@pytest.mark.slow
def test_round_appends_episodes_with_disjoint_indices_seeds_and_provenance(dagger_dataset):
    ds_dir, config, stats = dagger_dataset
    assert stats["episodes_recorded"] == 2
    ds = open_dataset(ds_dir, load_images=False)
    new = [e for e in ds.episodes if not is_collected(e)]
    assert new == [dagger_episode_index(2, 0), dagger_episode_index(2, 1)] == [2_000_000, 2_000_001]
    for k, e in enumerate(new):
        attrs = ds.episode_attrs[e]
        # The legacy seed slot of round 2 (what the same round drew before numbering 2).
        assert attrs["seed"] == episode_seed(3, k, source=2) == 3 * 10_000 + 5500 + k < MAX_COLLECTION_SEED
        assert attrs["plan_item"].startswith("dagger_overtake_")
        assert attrs["config"]["dagger"] == config.to_dict()
        episode = ds.episode_id == e
        assert {ds.mode_names[int(m)] for m in ds.mode[episode & (ds.car == 0)]} == {"dagger"}
        assert ds.gate[episode & (ds.car == 0)].all()
    meta = json.loads((ds_dir / "dataset.json").read_text())
    assert meta["dagger_rounds"] == [{**config.to_dict(), "learner_epoch": 7}]
    assert "dagger" in composition(ds)

    again = dagger_round(ds_dir, config, progress=False)  # resumes: nothing left to record
    assert again["episodes_recorded"] == 0 and again["episodes_skipped"] == 2
    other = DaggerConfig(**{**config.to_dict(), "beta": 0.9})
    with pytest.raises(DatasetError, match="round 3"):  # the same round with other settings would mix them
        dagger_round(ds_dir, other, progress=False)


@pytest.mark.render
@pytest.mark.slow
def test_executed_commands_are_the_learners_on_every_frame_or_the_experts_label(dagger_dataset):
    ds_dir, config, _ = dagger_dataset
    ds = open_dataset(ds_dir)
    policy = DrivingPolicy.from_checkpoint(config.learner)
    from_expert = []
    for e in (dagger_episode_index(config.round, 0), dagger_episode_index(config.round, 1)):
        ego = (ds.episode_id == e) & (ds.car == 0)
        # Replaying the learner on the recorded frames gives its commands only if it
        # saw every frame, in order, from a reset at the episode's start.
        policy.reset()
        learner = np.array([policy.act(frame) for frame in ds.images[ego]])
        executed, labels = ds.executed[ego], ds.labels[ego]
        by_learner = np.all(np.abs(executed - learner) < 1e-6, axis=1)
        by_expert = np.all(np.abs(executed - labels) < 1e-6, axis=1)
        assert np.all(by_learner | by_expert)
        from_expert.append(by_expert & ~by_learner)
    share = np.concatenate(from_expert).mean()
    assert 0.2 < share < 0.6  # beta 0.4 over 60 control steps


def test_pixel_learner_needs_a_frame_before_each_command():
    class Echo:
        def reset(self):
            self.frames = []

        def act(self, frame):
            self.frames.append(frame)
            return np.array([0.1, 0.2], np.float32)

    echo = Echo()
    learner = PixelLearner(echo)
    learner.reset()
    learner.observe("frame0")
    assert learner(None, (), 0.0) == pytest.approx((0.1, 0.2))
    with pytest.raises(RuntimeError, match="observe"):
        learner(None, (), 0.04)  # no new frame: a stacked policy would lose sync
    assert echo.frames == ["frame0"]


def test_bad_round_settings_are_refused(tmp_path):
    with pytest.raises(ValueError, match="round"):
        DaggerConfig(learner="x.pt", round=0)
    with pytest.raises(ValueError, match="beta"):
        DaggerConfig(learner="x.pt", beta=1.5)
    with pytest.raises(ValueError, match="unknown plan"):
        DaggerConfig(learner="x.pt", plan="nope")
    with pytest.raises(FileNotFoundError, match="rc-testbed collect"):
        dagger_round(tmp_path / "missing", DaggerConfig(learner="x.pt"))


@pytest.mark.render
@pytest.mark.slow
def test_a_dataset_made_before_numbering_2_gets_its_rounds_at_the_old_indices(dagger_dataset, tmp_path):
    _, config, _ = dagger_dataset
    ds = tmp_path / "legacy"
    collect(ds, CollectConfig(plan="overtake", episodes=1, episode_seconds=0.6, seed=3), progress=False)
    meta = json.loads((ds / "dataset.json").read_text())
    del meta["numbering"]  # what every dataset made before numbering 2 looks like
    (ds / "dataset.json").write_text(json.dumps(meta))
    legacy_round = DaggerConfig(**{**config.to_dict(), "round": 1, "episodes": 1, "episode_seconds": 0.6})
    dagger_round(ds, legacy_round, progress=False)
    attrs = open_dataset(ds, load_images=False).episode_attrs
    assert sorted(attrs) == [0, 5000] and attrs[5000]["seed"] == 3 * 10_000 + 5000
    with pytest.raises(DatasetError, match="at most 10 DAgger rounds of 500 episodes"):
        dagger_round(ds, DaggerConfig(**{**legacy_round.to_dict(), "round": 11}), progress=False)
