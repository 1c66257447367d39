import numpy as np
import pytest
import torch
import torch.nn as nn

from rc_testbed.policy import ARCHS, build, preset
from rc_testbed.policy.checkpoint import load_model, save_checkpoint
from rc_testbed.policy.layers import normalise_pixels, run_convs
from rc_testbed.policy.saliency import overlay, visual_backprop

torch.set_num_threads(1)


class RegionNet(nn.Module):
    """Hand-built: the convs only ever see the pixels inside one box, so nothing
    outside it can influence the output. Same conv geometry as the policies."""

    def __init__(self, size=80, box=(10, 30, 45, 70)):
        super().__init__()
        self.convs = nn.ModuleList([nn.Conv2d(3, 4, 5, 2), nn.Conv2d(4, 4, 5, 2), nn.Conv2d(4, 4, 3, 1)])
        for conv in self.convs:
            nn.init.uniform_(conv.weight, 0.0, 0.1)
            nn.init.zeros_(conv.bias)
        self.act = nn.ReLU()
        region = torch.zeros(1, 1, size, size)
        y0, y1, x0, x1 = box
        region[..., y0:y1, x0:x1] = 1.0
        self.register_buffer("region", region)

    def conv_maps(self, pixels):
        x = (normalise_pixels(pixels)[:, -1] + 1.0) * self.region  # (B, 3, H, W), zero outside the box
        return run_convs(self.convs, self.act, x)

    def forward(self, pixels):
        return self.conv_maps(pixels)[-1].mean((1, 2, 3))


def test_mask_peaks_in_the_only_region_that_matters():
    box = (10, 30, 45, 70)
    net = RegionNet(box=box)
    pixels = torch.randint(0, 256, (2, 1, 80, 80, 3), dtype=torch.uint8)
    mask = visual_backprop(net, pixels)
    assert mask.shape == (2, 1, 80, 80)
    y0, y1, x0, x1 = box
    k = 5  # first layer's kernel: the mask may spread this far past the box (receptive field), no further
    for m in mask[:, 0]:
        inside = m[y0:y1, x0:x1]
        far = m.clone()
        far[y0 - k : y1 + k, x0 - k : x1 + k] = 0
        assert inside.max() == 1.0 and far.max() == 0.0
        assert inside.sum() > 0.8 * m.sum()
        peak = np.unravel_index(int(m.argmax()), m.shape)
        assert y0 <= peak[0] < y1 and x0 <= peak[1] < x1
    # The network's output indeed ignores everything outside the box.
    other = pixels.clone()
    other[:, :, :y0] = 0
    assert torch.allclose(net(pixels), net(other))


@pytest.mark.parametrize("arch", ARCHS)
def test_mask_size_and_range_for_each_architecture(tmp_path, arch):
    torch.manual_seed(0)
    config = preset(arch)
    save_checkpoint(tmp_path / "p.pt", build(config))
    model, _ = load_model(tmp_path / "p.pt")
    pixels = np.random.default_rng(0).integers(0, 256, (2, config.n_frames, 80, 80, 3), dtype=np.uint8)
    mask = visual_backprop(model, pixels)
    assert mask.shape == (2, 1 if arch == "cnn2d" else config.n_frames, 80, 80)
    assert mask.dtype == torch.float32 and mask.min() >= 0.0 and mask.max() <= 1.0
    assert mask.flatten(1).max(1).values.eq(1.0).all()
    assert torch.isfinite(mask).all() and mask.std() > 0


def test_odd_input_size_uses_output_padding():
    config = preset("cnn3d").__class__(arch="cnn3d", n_frames=2, input_size=67, widths=(4, 4, 4, 4, 4), hidden=8)
    mask = visual_backprop(build(config), torch.randint(0, 256, (1, 2, 67, 67, 3), dtype=torch.uint8))
    assert mask.shape == (1, 2, 67, 67)


def test_overlay_tints_salient_pixels():
    frame = np.zeros((160, 160, 3), np.uint8)
    mask = np.zeros((80, 80), np.float32)
    mask[:, 40:] = 1.0
    out = overlay(frame, mask)
    assert out.shape == frame.shape and out.dtype == np.uint8
    assert out[:, :70].max() == 0 and out[:, 90:, 2].min() > 150


@pytest.mark.slow
def test_trained_policy_looks_at_the_label_bar(tmp_path):
    """The synthetic frames carry their labels in one bright bar: after training, the
    2D-CNN's mask should sit on it (seeded, deterministic on the CPU)."""
    import dataclasses

    from rc_testbed.data import open_dataset
    from rc_testbed.data.synthetic import make_synthetic_dataset
    from rc_testbed.policy import TrainConfig
    from rc_testbed.policy.train import train

    ds = open_dataset(
        make_synthetic_dataset(tmp_path / "ds", episodes=3, frames=50, image_size=32, seed=0), image_size=80
    )
    # Whole frames, explicitly: the label bar may lie anywhere in the frame.
    # lr set here: the test is about saliency, not about the training defaults.
    config = TrainConfig(
        policy=dataclasses.replace(preset("cnn2d"), dropout=0.0, crop=(0, 1, 0, 1)),
        epochs=6,
        batch_size=16,
        lr=2e-3,
        augment=False,
        seed=0,
        num_threads=1,
    )
    train(config, ds, tmp_path / "run", device="cpu", verbose=False)
    trained, _ = load_model(tmp_path / "run" / "checkpoint.pt")
    torch.manual_seed(0)
    untrained = build(config.policy)
    ends = ds.windows(1)
    bar = ds.images[ends].min(-1) >= 90  # the bar is at least 96 bright, the noise below 40

    def median_ratio(model):
        masks = visual_backprop(model, ds.stack(ends, 1))[:, -1].numpy()
        return float(np.median([m[b].mean() / m[~b].mean() for m, b in zip(masks, bar)]))

    trained_ratio = median_ratio(trained)
    assert trained_ratio > 3.0 and trained_ratio > 2 * median_ratio(untrained)
