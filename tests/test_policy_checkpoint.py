import dataclasses

import pytest
import torch

from rc_testbed.policy import build, preset
from rc_testbed.policy.checkpoint import CheckpointMismatch, load_checkpoint, load_model, load_weights, save_checkpoint
from rc_testbed.policy.config import TrainConfig


@pytest.mark.parametrize("arch", ["cnn2d", "cnn3d", "lrcn"])
def test_round_trip_bit_for_bit(tmp_path, arch):
    torch.manual_seed(1)
    config = preset(arch)
    model = build(config)
    opt = torch.optim.AdamW(model.parameters())
    x = torch.randint(0, 256, (2, config.n_frames, 80, 80, 3), dtype=torch.uint8)
    model(x).sum().backward()
    opt.step()
    path = tmp_path / "ckpt.pt"
    save_checkpoint(
        path,
        model,
        train_config=TrainConfig(policy=config),
        epoch=4,
        optimizer=opt,
        extra={"best_val": 0.5, "history": {"val_loss": [1.0, 0.5]}},
    )
    raw = torch.load(path, weights_only=True)  # primitives and tensors only
    assert raw["epoch"] == 4 and raw["config"]["arch"] == arch
    loaded, ckpt = load_model(path)
    assert loaded.config == config
    for k, v in model.state_dict().items():
        assert torch.equal(loaded.state_dict()[k], v), k
    assert TrainConfig.from_dict(ckpt["train_config"]).policy == config
    opt2 = torch.optim.AdamW(loaded.parameters())
    opt2.load_state_dict(ckpt["optimizer"])
    for a, b in zip(opt.state_dict()["state"].values(), opt2.state_dict()["state"].values()):
        assert torch.equal(a["exp_avg"], b["exp_avg"])
    loaded.eval(), model.eval()
    assert torch.equal(loaded(x), model(x))


def test_wrong_architecture_error_names_both(tmp_path):
    path = tmp_path / "c.pt"
    save_checkpoint(path, build(preset("cnn3d")))
    with pytest.raises(CheckpointMismatch, match=r"cnn3d.*model is a cnn2d"):
        load_weights(build(preset("cnn2d")), path)
    with pytest.raises(CheckpointMismatch, match="cnn3d.*not the requested lrcn"):
        load_model(path, arch="lrcn")


def test_wrong_shape_error_lists_tensors(tmp_path):
    path = tmp_path / "c.pt"
    save_checkpoint(path, build(preset("cnn2d")))
    narrow = build(dataclasses.replace(preset("cnn2d"), widths=(8, 8, 8, 8, 8)))
    with pytest.raises(
        CheckpointMismatch,
        match=r"widths \[12.*widths \[8.*convs\.0\.weight: checkpoint \(12, 3, 5, 5\) vs model \(8, 3, 5, 5\)",
    ):
        load_weights(narrow, path)


def test_not_a_checkpoint(tmp_path):
    path = tmp_path / "x.pt"
    torch.save({"a": torch.zeros(1)}, path)
    with pytest.raises(CheckpointMismatch, match="not an rc_testbed policy checkpoint"):
        load_checkpoint(path)
