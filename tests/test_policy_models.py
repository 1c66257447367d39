import dataclasses

import pytest
import torch

from rc_testbed.policy import ARCHS, PolicyConfig, build, preset
from rc_testbed.policy.cnn3d import temporal_kernel
from rc_testbed.policy.config import TrainConfig, conv_output_size
from rc_testbed.policy.models import policy_loss

torch.set_num_threads(1)


def _pixels(config, batch=2, seed=0):
    g = torch.Generator().manual_seed(seed)
    s = config.input_size
    return torch.randint(0, 256, (batch, config.n_frames, s, s, 3), generator=g, dtype=torch.uint8)


@pytest.mark.parametrize("arch", ARCHS)
def test_default_output_shape_and_range(arch):
    config = preset(arch)
    model = build(config).eval()
    out = model(_pixels(config, batch=3))
    assert out.shape == (3, 2) and out.dtype == torch.float32
    assert torch.all(out.abs() <= 1.0)
    # Saturating inputs still stay in range (tanh head), even with huge weights.
    with torch.no_grad():
        for p in model.parameters():
            p.mul_(50.0)
    out = model(_pixels(config, batch=3, seed=1))
    assert torch.all(out.abs() <= 1.0) and torch.isfinite(out).all()


@pytest.mark.parametrize("arch", ARCHS)
def test_paper_preset_builds_paper_network(arch):
    config = preset(arch, "paper")
    assert config.widths == (24, 32, 64, 64, 64) and config.input_size == 160
    assert config.n_frames == (1 if arch == "cnn2d" else 3)
    model = build(config).eval()
    with torch.no_grad():
        out = model(_pixels(config, batch=1))
    assert out.shape == (1, 2)
    if arch == "cnn3d":
        kernels = [tuple(c.kernel_size) for c in model.convs]
        assert kernels == [(5, 5, 5)] * 3 + [(3, 3, 3)] * 2  # literally the paper's kernels for 3 frames
        assert [tuple(c.stride) for c in model.convs] == [(1, 2, 2)] * 3 + [(1, 1, 1)] * 2
        assert model.head[2].out_features == 1152


def test_temporal_kernel_rule():
    assert [temporal_kernel(5, t) for t in (1, 2, 3, 4)] == [1, 3, 5, 5]
    assert [temporal_kernel(3, t) for t in (1, 2, 3)] == [1, 3, 3]


def test_cnn3d_and_lrcn_read_older_frames_cnn2d_does_not():
    for arch in ARCHS:
        config = dataclasses.replace(preset(arch), dropout=0.0)
        torch.manual_seed(0)
        model = build(config).eval()
        x = _pixels(config, batch=1)
        y = x.clone()
        if config.n_frames > 1:
            y[:, 0] = 255 - y[:, 0]  # change only the oldest frame
        with torch.no_grad():
            changed = not torch.allclose(model(x), model(y))
        assert changed == (arch != "cnn2d")


def test_config_validation():
    with pytest.raises(ValueError, match="arch"):
        PolicyConfig(arch="mlp")
    with pytest.raises(ValueError, match="one frame"):
        PolicyConfig(arch="cnn2d", n_frames=3)
    with pytest.raises(ValueError, match="too small"):
        PolicyConfig(input_size=40)
    with pytest.raises(ValueError, match="widths"):
        PolicyConfig(widths=(8, 8))
    with pytest.raises(ValueError, match="preset"):
        preset("cnn3d", "huge")
    with pytest.raises(ValueError, match="epochs"):
        TrainConfig(epochs=0)
    assert conv_output_size(80) == 3 and conv_output_size(160) == 13


def test_config_dict_round_trip():
    config = TrainConfig(policy=preset("lrcn", "paper"), epochs=3)
    assert TrainConfig.from_dict(config.to_dict()) == config
    with pytest.raises(ValueError, match="unknown"):
        PolicyConfig.from_dict({"arch": "cnn3d", "colour": 1})


def test_loss_is_sum_of_per_output_mse():
    pred = torch.tensor([[0.5, 0.0], [0.0, 1.0]])
    target = torch.tensor([[0.0, 0.0], [0.0, 0.0]])
    loss, parts = policy_loss(pred, target)
    assert parts["steering"].item() == pytest.approx(0.125)
    assert parts["throttle"].item() == pytest.approx(0.5)
    assert loss.item() == pytest.approx(0.625)
