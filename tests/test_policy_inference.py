import dataclasses

import cv2
import numpy as np
import pytest
import torch

from rc_testbed.policy import build, preset
from rc_testbed.policy.checkpoint import save_checkpoint
from rc_testbed.policy.inference import DrivingPolicy

torch.set_num_threads(1)


def _frame(value: int, size: int = 160) -> np.ndarray:
    return np.full((size, size, 3), value, dtype=np.uint8)


@pytest.fixture
def policy(tmp_path):
    config = dataclasses.replace(preset("cnn3d"), n_frames=3, frame_stride=2)
    torch.manual_seed(0)
    save_checkpoint(tmp_path / "p.pt", build(config))
    return DrivingPolicy.from_checkpoint(tmp_path / "p.pt")


def test_act_returns_two_commands_in_range(policy):
    policy.reset()
    out = policy.act(np.random.default_rng(0).integers(0, 256, (160, 160, 3), dtype=np.uint8))
    assert out.shape == (2,) and out.dtype == np.float32 and np.all(np.abs(out) <= 1)
    assert policy.n_frames == 3 and policy.frame_stride == 2 and policy.config.arch == "cnn3d"


def test_queue_fills_with_first_frame_then_slides(policy):
    policy.reset()
    policy.act(_frame(10))
    assert [int(f[0, 0, 0]) for f in policy.frame_stack()] == [10, 10, 10]
    for v in (11, 12, 13, 14):
        policy.act(_frame(v))
    # stride 2: newest, two back, four back; oldest first
    assert [int(f[0, 0, 0]) for f in policy.frame_stack()] == [10, 12, 14]
    policy.act(_frame(15))
    assert [int(f[0, 0, 0]) for f in policy.frame_stack()] == [11, 13, 15]
    policy.reset()
    policy.act(_frame(99))
    assert [int(f[0, 0, 0]) for f in policy.frame_stack()] == [99, 99, 99]


def test_act_equals_network_on_the_resized_stack(policy):
    rng = np.random.default_rng(1)
    frames = [rng.integers(0, 256, (160, 160, 3), dtype=np.uint8) for _ in range(5)]
    policy.reset()
    for f in frames:
        out = policy.act(f)
    size = policy.config.input_size
    top, bottom, left, right = (int(round(v * 160)) for v in policy.config.crop)  # the policy's view of the frame
    small = [cv2.resize(f[top:bottom, left:right], (size, size), interpolation=cv2.INTER_AREA) for f in frames]
    stack = torch.from_numpy(np.stack([small[0], small[2], small[4]]))[None]
    with torch.inference_mode():
        expected = policy.model(stack)[0].numpy()
    np.testing.assert_allclose(out, expected, rtol=0, atol=1e-6)
    # Stateless network: the same stack gives the same answer again.
    policy.reset()
    for f in frames:
        again = policy.act(f)
    np.testing.assert_array_equal(out, again)


def test_rejects_bad_frames(policy):
    with pytest.raises(ValueError, match="uint8"):
        policy.act(np.zeros((160, 160, 3), np.float32))
    with pytest.raises(RuntimeError):
        policy.reset() or policy.frame_stack()


def test_single_frame_policy(tmp_path):
    save_checkpoint(tmp_path / "c.pt", build(preset("cnn2d")))
    p = DrivingPolicy.from_checkpoint(tmp_path / "c.pt")
    p.act(_frame(3))
    p.act(_frame(4))
    assert p.frame_stack().shape == (1, 80, 80, 3) and int(p.frame_stack()[0, 0, 0, 0]) == 4
