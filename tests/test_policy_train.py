import json

import numpy as np
import pytest
import torch

from rc_testbed.data.episodes import dagger_episode_index, episode_source, is_collected
from rc_testbed.data.synthetic import make_synthetic_dataset
from rc_testbed.policy import PolicyConfig, TrainConfig
from rc_testbed.policy.arrays import ArrayDataset, synthetic_arrays
from rc_testbed.policy.checkpoint import load_checkpoint, load_model
from rc_testbed.policy.loader import GateViolation, WindowLoader
from rc_testbed.policy.train import lr_at, split_episodes, train

# Whole frames: the synthetic images carry their labels anywhere in the frame.
TINY = dict(input_size=64, widths=(6, 8, 8, 8, 8), hidden=16, lstm_hidden=8, dropout=0.1, crop=(0, 1, 0, 1))


def tiny(arch, **kw):
    return PolicyConfig(arch=arch, n_frames=1 if arch == "cnn2d" else 2, **{**TINY, **kw})


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory):
    return make_synthetic_dataset(tmp_path_factory.mktemp("data") / "ds", episodes=3, frames=50, image_size=32, seed=0)


def test_loss_falls_and_artefacts_written(data_dir, tmp_path):
    config = TrainConfig(policy=tiny("cnn2d", dropout=0.0), epochs=8, batch_size=16, lr=3e-3, augment=False)
    m = train(config, data_dir, tmp_path, device="cpu", verbose=False)
    losses = m["history"]["train_loss"]
    assert losses[-1] < 0.5 * losses[0]
    for name in ("checkpoint.pt", "best.pt", "config.json", "metrics.json", "loss.png"):
        assert (tmp_path / name).exists(), name
    saved = json.loads((tmp_path / "metrics.json").read_text())
    assert {"r2_steering", "r2_throttle"} <= set(saved) and len(saved["history"]["val_loss"]) == 8
    assert saved["val_episodes"] and not set(saved["val_episodes"]) & set(saved["train_episodes"])
    assert json.loads((tmp_path / "config.json").read_text())["train"] == config.to_dict()
    assert load_checkpoint(tmp_path / "checkpoint.pt")["epoch"] == 8


def test_best_checkpoint_scores_are_those_of_best_pt(tmp_path):
    """metrics.json's best_checkpoint block scores the weights in best.pt, not the final ones."""
    from rc_testbed.policy.metrics import regression_report
    from rc_testbed.policy.train import predict

    ds = synthetic_arrays(episodes=4, frames=40, image_size=64, seed=4)
    config = TrainConfig(policy=tiny("cnn2d"), epochs=4, batch_size=16, seed=1)
    m = train(config, ds, tmp_path, device="cpu", verbose=False)
    best = m["best_checkpoint"]
    assert best["epoch"] == load_checkpoint(tmp_path / "best.pt")["epoch"] == m["best_epoch"]
    model, _ = load_model(tmp_path / "best.pt")
    val_ends = ds.windows(1, 1, gated_only=True, episodes=m["val_episodes"])
    pred, target = predict(model, WindowLoader(ds, val_ends, 1, 1, 256), torch.device("cpu"))
    report = regression_report(target, pred)
    assert best["r2_steering"] == pytest.approx(report["r2_steering"], abs=1e-6)
    assert best["r2_throttle"] == pytest.approx(report["r2_throttle"], abs=1e-6)
    assert json.loads((tmp_path / "metrics.json").read_text())["best_checkpoint"] == best


@pytest.mark.parametrize("arch", ["cnn3d", "lrcn"])
def test_stacked_architectures_train(data_dir, tmp_path, arch):
    m = train(TrainConfig(policy=tiny(arch), epochs=2, batch_size=16), data_dir, tmp_path, device="cpu", verbose=False)
    assert np.isfinite(m["r2_steering"]) and m["val_windows"] > 0
    model, _ = load_model(tmp_path / "best.pt")
    assert model.config.arch == arch


def test_resume_matches_uninterrupted_run(tmp_path):
    ds = synthetic_arrays(episodes=3, frames=40, image_size=64, seed=2)
    config = TrainConfig(policy=tiny("lrcn"), epochs=3, batch_size=16, seed=5)  # dropout + augmentation on
    full = train(config, ds, tmp_path / "full", device="cpu", verbose=False)

    def interrupt(epoch, history):
        if epoch == 0:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        train(config, ds, tmp_path / "cut", device="cpu", verbose=False, on_epoch_end=interrupt)
    assert load_checkpoint(tmp_path / "cut" / "checkpoint.pt")["epoch"] == 1  # Ctrl-C kept the finished epoch
    resumed = train(config, ds, tmp_path / "cut", device="cpu", verbose=False, resume=True)
    a = load_checkpoint(tmp_path / "full" / "checkpoint.pt")["model"]
    b = load_checkpoint(tmp_path / "cut" / "checkpoint.pt")["model"]
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert resumed["history"] == full["history"]
    with pytest.raises(ValueError, match="another config"):
        train(
            TrainConfig(policy=tiny("lrcn"), epochs=3, batch_size=8, seed=5),
            ds,
            tmp_path / "cut",
            device="cpu",
            verbose=False,
            resume=True,
        )


def test_same_seed_same_weights(tmp_path):
    ds = synthetic_arrays(episodes=3, frames=30, image_size=64, seed=1)
    config = TrainConfig(policy=tiny("cnn2d"), epochs=1, batch_size=16, seed=3)
    train(config, ds, tmp_path / "a", device="cpu", verbose=False)
    train(config, ds, tmp_path / "b", device="cpu", verbose=False)
    a = load_checkpoint(tmp_path / "a" / "checkpoint.pt")["model"]
    b = load_checkpoint(tmp_path / "b" / "checkpoint.pt")["model"]
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_ungated_labels_are_never_read(tmp_path):
    ds = synthetic_arrays(episodes=3, frames=40, image_size=64, seed=0, gate_every=3)
    ds.labels[~ds.gate] = 1e6  # poison: one read would blow the loss up
    m = train(TrainConfig(policy=tiny("cnn3d"), epochs=2, batch_size=16), ds, tmp_path, device="cpu", verbose=False)
    assert max(m["history"]["train_loss"] + m["history"]["val_loss"]) < 10.0
    # Ungated frames still serve as inputs: windows ending on a gated frame may contain them.
    ends = ds.windows(2, 1)
    assert (~ds.gate[ends - 1]).any()


def test_loader_rejects_ungated_windows():
    ds = synthetic_arrays(episodes=2, frames=20, image_size=64, gate_every=4)
    with pytest.raises(GateViolation):
        WindowLoader(ds, np.arange(5, 15), 1, 1, 4)
    loader = WindowLoader(ds, ds.windows(3, 2), 3, 2, 8, shuffle=True, augment=True, seed=0)
    seen = []
    for pixels, labels in loader.epoch(0):
        assert pixels.dtype == torch.float32 and pixels.shape[1:] == (3, 64, 64, 3)
        assert pixels.min() >= 0 and pixels.max() <= 255
        seen.append(labels)
    assert torch.cat(seen).shape[0] == len(ds.windows(3, 2))
    first = [lab for _, lab in loader.epoch(1)][0]
    assert torch.equal(first, [lab for _, lab in loader.epoch(1)][0])  # seeded by (seed, epoch)


def test_split_by_episode():
    train_eps, val_eps = split_episodes([0, 1, 2], 0.2, seed=0)
    assert len(val_eps) == 1 and sorted(train_eps + val_eps) == [0, 1, 2]
    assert split_episodes(range(10), 0.2, seed=4) == split_episodes(range(10), 0.2, seed=4)
    assert len(split_episodes(range(10), 0.2, seed=4)[1]) == 2
    assert len(split_episodes([3, 7], 0.9, seed=0)[0]) == 1  # always train on something
    with pytest.raises(ValueError, match="at least 2 episodes"):
        split_episodes([0], 0.2, seed=0)


def test_split_of_collected_episodes_survives_dagger_rounds():
    collected = list(range(80))
    before = split_episodes(collected, 0.2, seed=0)
    round_1 = [dagger_episode_index(1, k) for k in range(40)]
    round_2 = [dagger_episode_index(2, k) for k in range(20)]
    train_eps, val_eps = split_episodes(collected + round_1 + round_2, 0.2, seed=0)
    assert [e for e in val_eps if is_collected(e)] == before[1]  # no collected episode changes side
    assert len(set(val_eps) & set(round_1)) == 8 and len(set(val_eps) & set(round_2)) == 4
    assert sorted(train_eps + val_eps) == collected + round_1 + round_2


def test_an_episodes_source_is_read_from_its_stored_attributes():
    # What the episode says wins over where its index lies (a renumbered or merged dataset).
    assert episode_source(7, {"config": {"dagger": {"round": 3}}}) == 3
    assert episode_source(dagger_episode_index(2, 0), {"config": {"collect": {}}}) == 0
    assert episode_source(dagger_episode_index(2, 5)) == 2 and episode_source(12) == 0
    round_3 = {e: {"config": {"dagger": {"round": 3}}} for e in range(100, 110)}
    collected = {e: {"config": {"collect": {}}} for e in range(10)}
    _, val_eps = split_episodes(list(collected) + list(round_3), 0.2, seed=0, episode_attrs={**collected, **round_3})
    assert len([e for e in val_eps if e in round_3]) == 2 and len([e for e in val_eps if e in collected]) == 2


def test_lr_schedule_one_cycle():
    lrs = [lr_at(s, 100, 1.0, 0.1) for s in range(100)]
    assert lrs[9] == pytest.approx(1.0) and lrs[0] == pytest.approx(0.1)
    assert all(a >= b for a, b in zip(lrs[10:], lrs[11:])) and lrs[-1] < 0.02


def test_array_dataset_matches_reader_contract(data_dir):
    from rc_testbed.data import open_dataset

    real = open_dataset(data_dir, image_size=64)
    assert real.images.shape[1:] == (64, 64, 3)
    fake = ArrayDataset(real.images, real.labels, real.gate, real.episode_id, real.car)
    # The reader also splits on `segment`; the stand-in only on (episode, car), so it sees fewer boundaries.
    assert set(real.windows(2, 1)) <= set(fake.windows(2, 1))
    assert np.array_equal(real.stack(real.windows(2, 1)[:4], 2), fake.stack(real.windows(2, 1)[:4], 2))


def test_init_from_starts_at_the_checkpoints_weights_and_refuses_another_network(data_dir, tmp_path):
    first = TrainConfig(policy=tiny("cnn2d"), epochs=2, batch_size=16, lr=3e-3, augment=False)
    train(first, data_dir, tmp_path / "first", device="cpu", verbose=False)
    start = load_checkpoint(tmp_path / "first" / "best.pt")["model"]
    # A learning rate too small to move the weights: fine-tuning must begin where `first` ended.
    tuned = TrainConfig(
        policy=tiny("cnn2d"),
        epochs=1,
        batch_size=16,
        lr=1e-12,
        augment=False,
        seed=5,
        init_from=str(tmp_path / "first" / "best.pt"),
    )
    train(tuned, data_dir, tmp_path / "tuned", device="cpu", verbose=False)
    after = load_checkpoint(tmp_path / "tuned" / "checkpoint.pt")["model"]
    fresh = TrainConfig(policy=tiny("cnn2d"), epochs=1, batch_size=16, lr=1e-12, augment=False, seed=5)
    train(fresh, data_dir, tmp_path / "fresh", device="cpu", verbose=False)
    scratch = load_checkpoint(tmp_path / "fresh" / "checkpoint.pt")["model"]
    for name, weight in start.items():
        if weight.is_floating_point():
            torch.testing.assert_close(after[name], weight, rtol=0, atol=1e-6)
    assert any(not torch.allclose(scratch[k], start[k]) for k in start if start[k].is_floating_point())

    other = TrainConfig(
        policy=tiny("cnn2d", hidden=32), epochs=1, batch_size=16, init_from=str(tmp_path / "first" / "best.pt")
    )
    with pytest.raises(ValueError, match="--init"):
        train(other, data_dir, tmp_path / "other", device="cpu", verbose=False)
