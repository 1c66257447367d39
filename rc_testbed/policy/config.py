"""Configuration of the behavioural-cloning policies and of their training.

Two presets exist for every architecture:

* `paper`  - what the OP-CAS paper describes: 160 px input (the camera's native
  size; the paper's 157 px is a crop we cannot reproduce exactly, and 160 keeps one
  resize out of the pipeline), channels 24/32/64/64/64, 3 stacked frames for the
  3D-CNN and the LRCN, a 1152-unit dense layer (Fig. 3 read literally). This is a
  GPU preset: the 3D-CNN has about 37 M parameters, almost all in the dense layer.
* `default` - a lighter network that trains in minutes on a 2-core CPU: 80 px input
  (the smallest size at which the five unpadded convolutions still leave a 3 x 3
  map), half the paper's channels and a 128-unit dense layer. Same layer count,
  kernels, strides and activations as the paper, so saliency and the Table I
  comparison keep their meaning; about 20x cheaper per sample than `paper`.

Both presets see the whole fisheye, as the paper did. `crop=view.FORWARD_CROP`
(`train --view forward`) keeps only the forward 80 x 80 px at native resolution;
measured on the same 80-episode set it kept lanes worse and overtook no better
(README, Results).

Frame stacks: `n_frames` frames, `frame_stride` dataset frames apart (the dataset
runs at 25 Hz, so stride 1 is 40 ms between frames), oldest first.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from rc_testbed.config import from_dict
from rc_testbed.data.view import FULL_FRAME, validate_crop

ARCHS = ("cnn2d", "cnn3d", "lrcn")
PRESETS = ("default", "paper")

CAMERA_SIZE_PX = 160  # the fisheye camera's image side; policies resize from this

# The paper's five conv layers as (spatial kernel, spatial stride); no spatial padding
# (PilotNet-style "valid" convolutions). Temporal kernels: see cnn3d.py.
CONV_LAYERS = ((5, 2), (5, 2), (5, 2), (3, 1), (3, 1))


@dataclass(frozen=True)
class PolicyConfig:
    """One policy network: its architecture and input.

    arch:         "cnn2d" (one frame), "cnn3d" (stacked frames, the paper's OP-CAS
                  network) or "lrcn" (per-frame CNN encoder + LSTM).
    n_frames:     frames per input stack (1 for cnn2d).
    frame_stride: dataset frames between consecutive stacked frames (>= 1).
    input_size:   model input side in pixels (square); camera frames are resized to it.
    crop:         (top, bottom, left, right) fractions of the camera frame kept before
                  the resize (view.py); (0, 1, 0, 1), the default, is the whole frame.
    widths:       output channels of the five conv layers (5x5 s2, 5x5 s2, 5x5 s2, 3x3 s1, 3x3 s1).
    hidden:       units of the dense layer after the flatten (cnn2d, cnn3d) or of the
                  per-frame feature fed to the LSTM (lrcn).
    lstm_hidden:  LSTM state size (lrcn only).
    dropout:      dropout probability before each dense layer.
    """

    arch: str = "cnn3d"
    n_frames: int = 3
    frame_stride: int = 1
    input_size: int = 80
    crop: tuple[float, float, float, float] = FULL_FRAME
    widths: tuple[int, ...] = (12, 16, 32, 32, 32)
    hidden: int = 128
    lstm_hidden: int = 64
    dropout: float = 0.2

    def __post_init__(self):
        if self.arch not in ARCHS:
            raise ValueError(f"arch must be one of {ARCHS}, got {self.arch!r}")
        if self.n_frames < 1 or self.frame_stride < 1:
            raise ValueError(f"n_frames and frame_stride must be >= 1, got {self.n_frames}, {self.frame_stride}")
        if self.arch == "cnn2d" and self.n_frames != 1:
            raise ValueError(f"cnn2d takes one frame, got n_frames={self.n_frames}")
        if len(self.widths) != 5 or min(self.widths) < 1:
            raise ValueError(f"widths must be five positive channel counts, got {self.widths}")
        # Five unpadded convs: three 5x5 stride 2, then two 3x3 stride 1.
        if conv_output_size(self.input_size) < 1:
            raise ValueError(f"input_size {self.input_size} px is too small for five unpadded convs (need >= 61)")
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"dropout must be in [0, 1), got {self.dropout}")
        if self.hidden < 1 or self.lstm_hidden < 1:
            raise ValueError("hidden and lstm_hidden must be >= 1")
        object.__setattr__(self, "widths", tuple(int(w) for w in self.widths))
        object.__setattr__(self, "crop", validate_crop(self.crop))

    @property
    def span(self) -> int:
        """Frames from the oldest to the newest frame of a stack, inclusive."""
        return (self.n_frames - 1) * self.frame_stride + 1

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["widths"] = list(self.widths)
        d["crop"] = list(self.crop)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> PolicyConfig:
        # Checkpoints written before the crop existed saw the whole frame.
        return from_dict(cls, {"crop": FULL_FRAME, **d})


def conv_output_size(size: int) -> int:
    """Side of the last feature map for an input side `size` (px), unpadded convs."""
    for kernel, stride in CONV_LAYERS:
        size = (size - kernel) // stride + 1
    return size


def preset(arch: str, name: str = "default") -> PolicyConfig:
    """The `default` (CPU-friendly) or `paper` configuration of an architecture."""
    if name not in PRESETS:
        raise ValueError(f"preset must be one of {PRESETS}, got {name!r}")
    n_frames = 1 if arch == "cnn2d" else 3  # Table I: 2D-CNN 1 stacked, 3D-CNN and LRCN 3 stacked
    if name == "paper":
        return PolicyConfig(
            arch=arch,
            n_frames=n_frames,
            input_size=CAMERA_SIZE_PX,
            widths=(24, 32, 64, 64, 64),
            hidden=1152,
            lstm_hidden=128,
            dropout=0.2,
        )
    return PolicyConfig(arch=arch, n_frames=n_frames)


@dataclass(frozen=True)
class TrainConfig:
    """How one policy is trained.

    epochs:        passes over the training windows.
    batch_size:    samples per optimiser step.
    lr:            peak learning rate of AdamW (one-cycle: linear warm-up over
                   `warmup_frac` of the steps, then cosine decay to lr / 100).
    weight_decay:  AdamW decoupled weight decay.
    val_fraction:  share of episodes held out (at least one, split seeded by `seed`).
    augment:       random brightness (x0.7-1.3) and shifts (<= `shift_px` px) per
                   sample, the same for every frame of a stack. No horizontal flip:
                   the track is driven in one direction and the lanes are not
                   mirror-symmetric, so a flip (even with steering negated) would
                   teach driving in the wrong lane.
    seed:          seeds the split, the shuffles, the augmentation and the weights.
    min_history_frames: a label frame needs this many frames (itself included) of its
                   segment behind it, beyond what the stack needs; Table I sets it to
                   the largest span so every architecture is scored on the same frames.
    num_threads:   torch CPU threads (None: leave torch's setting alone).
    init_from:     a checkpoint whose weights training starts from (fine-tuning, e.g.
                   on a dataset a DAgger round extended); its network must be
                   `policy` exactly. None: seeded random initialisation.
    label_lead_frames: delay-aware targets from the stored columns: the window ending
                   at frame i learns the expert's label of frame i + k (same segment,
                   gated), the command for the state a delay of k frames will reach.
                   For datasets recorded under the `ideal` interface, whose expert did
                   not compensate a delay (about 1 for the paper car's ~38 ms). Datasets
                   recorded with a delay hold compensated labels already: keep 0.
    """

    policy: PolicyConfig = field(default_factory=PolicyConfig)
    epochs: int = 10
    batch_size: int = 64
    lr: float = 1e-3  # 2e-3 diverged in epoch 3 on an 80-episode set (validation R2 fell below 0)
    weight_decay: float = 1e-4
    warmup_frac: float = 0.1
    val_fraction: float = 0.2
    augment: bool = True
    shift_px: int = 4
    seed: int = 0
    min_history_frames: int = 1
    num_threads: int | None = 2
    init_from: str | None = None
    label_lead_frames: int = 0

    def __post_init__(self):
        if isinstance(self.policy, dict):
            object.__setattr__(self, "policy", PolicyConfig.from_dict(self.policy))
        if self.epochs < 1 or self.batch_size < 1:
            raise ValueError(f"epochs and batch_size must be >= 1, got {self.epochs}, {self.batch_size}")
        if self.lr <= 0 or self.weight_decay < 0:
            raise ValueError(f"lr must be > 0 and weight_decay >= 0, got {self.lr}, {self.weight_decay}")
        if not 0.0 < self.val_fraction < 1.0:
            raise ValueError(f"val_fraction must be in (0, 1), got {self.val_fraction}")
        if not 0.0 <= self.warmup_frac < 1.0:
            raise ValueError(f"warmup_frac must be in [0, 1), got {self.warmup_frac}")
        if self.min_history_frames < 1:
            raise ValueError(f"min_history_frames must be >= 1, got {self.min_history_frames}")
        if self.shift_px < 0:
            raise ValueError(f"shift_px must be >= 0, got {self.shift_px}")
        if not 0 <= self.label_lead_frames <= 25:
            raise ValueError(f"label_lead_frames must be in [0, 25] (one second), got {self.label_lead_frames}")

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["policy"] = self.policy.to_dict()
        return d

    @classmethod
    def from_dict(cls, d: dict) -> TrainConfig:
        return from_dict(cls, d)
