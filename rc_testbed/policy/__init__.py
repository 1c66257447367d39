"""Behavioural-cloning policies (2D-CNN, 3D-CNN, LRCN), their training, and saliency masks.

from rc_testbed.policy import PolicyConfig, TrainConfig, preset, build
from rc_testbed.policy.train import train
from rc_testbed.policy.inference import DrivingPolicy
from rc_testbed.policy.saliency import visual_backprop
"""

from rc_testbed.policy.config import ARCHS, PolicyConfig, TrainConfig, preset
from rc_testbed.policy.models import build

__all__ = ["ARCHS", "PolicyConfig", "TrainConfig", "preset", "build"]
