"""The policy's view of a frame: crop boxes, and identical pixels in training and deployment."""

from __future__ import annotations

import numpy as np
import pytest

from rc_testbed.data import open_dataset
from rc_testbed.data.synthetic import make_synthetic_dataset
from rc_testbed.data.view import FORWARD_CROP, FULL_FRAME, crop_box, prepare_frame
from rc_testbed.policy.config import PolicyConfig, preset


def test_forward_crop_keeps_native_resolution_at_80px():
    # 160 px fisheye: rows 64..144, columns 40..120, so an 80 px input is 1:1 (no down-sampling).
    assert crop_box(160, 160, FORWARD_CROP) == (64, 144, 40, 120)
    frame = np.random.default_rng(0).integers(0, 256, (160, 160, 3), dtype=np.uint8)
    np.testing.assert_array_equal(prepare_frame(frame, 80, FORWARD_CROP), frame[64:144, 40:120])
    assert prepare_frame(frame, 160, FULL_FRAME) is not None and prepare_frame(frame, 160).shape == (160, 160, 3)


@pytest.mark.parametrize("crop", [(0.5, 0.5, 0, 1), (0, 1, 0.8, 0.2), (-0.1, 1, 0, 1), (0, 1.2, 0, 1)])
def test_bad_crops_are_refused(crop):
    with pytest.raises(ValueError, match="crop"):
        PolicyConfig(crop=crop)


def test_presets_and_old_checkpoints():
    assert preset("cnn3d").crop == preset("cnn3d", "paper").crop == FULL_FRAME  # the paper fed the whole image
    legacy = PolicyConfig(crop=FORWARD_CROP).to_dict()
    del legacy["crop"]
    assert PolicyConfig.from_dict(legacy).crop == FULL_FRAME  # written before crops existed


def test_training_and_deployment_see_the_same_pixels(tmp_path):
    data = make_synthetic_dataset(tmp_path / "ds", episodes=1, frames=8, image_size=160, seed=0)
    full = open_dataset(data)
    cropped = open_dataset(data, image_size=80, crop=FORWARD_CROP)
    assert cropped.crop == FORWARD_CROP
    for i in range(len(full.images)):
        np.testing.assert_array_equal(cropped.images[i], prepare_frame(full.images[i], 80, FORWARD_CROP))
