"""VisualBackProp (Bojarski et al. 2016): which pixels drive the network's decision.

For each conv layer take its post-activation feature maps and average them over
channels. Starting from the deepest average, scale it up to the previous layer's
size with a transposed convolution whose kernel is all ones (that layer's kernel
size, stride and padding), multiply pointwise with the previous layer's average,
and repeat down to the input; normalise the result to [0, 1].

Details fixed here:
* The networks use ELU, whose maps can be negative, so every channel average is
  min-max scaled to [0, 1] per sample before it is used (the original used ReLU
  maps, which are non-negative anyway). A constant average carries no spatial
  information and becomes all ones, neutral in the product.
  Caveat: VisualBackProp assumes "active" means "large positive", which ELU
  networks need not honour. Measured on `rc_testbed.data.synthetic` frames (the
  labels live in one bright bar), default preset at 80 px: the trained networks'
  mean mask on the bar was 1.3-65x that on the background (median over frames,
  varying with the seed); tiny networks at 64 px, whose deepest map is 1 x 1,
  produced masks that avoided the bar. The all-ones transposed convolutions also
  favour the centre of the deepest map (overlap counting), as in the original.
* 3D-CNN: the averages are (T, h, w) volumes and the transposed convolutions are
  3D, with the layer's (kt, k, k) kernel, (1, s, s) stride and 'same' temporal
  padding, so the mask has one map per input frame. LRCN: the mask is computed for
  the per-frame encoder, frame by frame. 2D-CNN: the newest frame only.
* Sizes: an unpadded conv drops up to stride - 1 trailing pixels; the transposed
  convolution's output_padding restores them (they get no support, as in the
  original). Should a size still not match (a layer type this code does not
  know), the upscaled map is resized to the target with (tri)linear interpolation.

A model takes part by offering `convs` (its conv modules, in order) and
`conv_maps(pixels)` (the post-activation output of each).
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import torch
import torch.nn.functional as F

from rc_testbed.data import open_dataset
from rc_testbed.data.view import prepare_frame
from rc_testbed.policy.checkpoint import load_model
from rc_testbed.policy.layers import PolicyNetwork

PURPLE_RGB = (170, 40, 255)  # the paper's Fig. 5 shows salient pixels in purple


def _unit(x: torch.Tensor) -> torch.Tensor:
    """Min-max scale each sample (dim 0) to [0, 1]; constant samples become ones."""
    flat = x.flatten(1)
    lo, hi = flat.min(1, keepdim=True).values, flat.max(1, keepdim=True).values
    span = hi - lo
    scaled = torch.where(span > 1e-12, (flat - lo) / span.clamp_min(1e-12), torch.ones_like(flat))
    return scaled.view_as(x)


def _upscale(mask: torch.Tensor, conv: torch.nn.Module, target: tuple[int, ...]) -> torch.Tensor:
    """Transposed conv with an all-ones kernel of `conv`'s geometry, to spatial size `target`."""
    dims = mask.dim() - 2
    kernel, stride, padding = (tuple(getattr(conv, a)) for a in ("kernel_size", "stride", "padding"))
    ones = torch.ones((1, 1) + kernel, dtype=mask.dtype, device=mask.device)
    natural = [(n - 1) * s - 2 * p + k for n, s, p, k in zip(mask.shape[2:], stride, padding, kernel)]
    extra = [t - n for t, n in zip(target, natural)]
    transpose = F.conv_transpose2d if dims == 2 else F.conv_transpose3d
    if all(0 <= e < s for e, s in zip(extra, stride)):
        return transpose(mask, ones, stride=stride, padding=padding, output_padding=tuple(extra))
    up = transpose(mask, ones, stride=stride, padding=padding)
    return F.interpolate(up, size=target, mode="bilinear" if dims == 2 else "trilinear", align_corners=False)


@torch.no_grad()
def visual_backprop(model: PolicyNetwork, inputs) -> torch.Tensor:
    """Saliency masks for a batch of frame stacks.

    inputs: pixels (B, T, H, W, 3) in [0, 255] (uint8 or float; tensor or array).
    Returns float32 (B, T_m, H, W) in [0, 1], where T_m is 1 for the 2D-CNN (its
    newest frame) and T for the 3D-CNN and the LRCN (one mask per frame, oldest first).
    """
    pixels = torch.as_tensor(np.asarray(inputs) if not torch.is_tensor(inputs) else inputs)
    pixels = pixels.to(next(model.parameters()).device)
    B, T, H, W = pixels.shape[:4]
    was_training = model.training
    model.eval()
    try:
        maps = model.conv_maps(pixels)  # each (N, C_i, *spatial_i)
    finally:
        model.train(was_training)
    avgs = [_unit(m.float().mean(1, keepdim=True)) for m in maps]  # each (N, 1, *spatial_i) in [0, 1]
    input_size = (H, W) if avgs[0].dim() == 4 else (avgs[0].shape[2], H, W)
    mask = avgs[-1]
    for i in range(len(avgs) - 1, -1, -1):
        target = tuple(avgs[i - 1].shape[2:]) if i > 0 else input_size
        mask = _upscale(mask, model.convs[i], target)
        if i > 0:
            mask = mask * avgs[i - 1]
    return _unit(mask).reshape(B, -1, H, W).float().cpu()  # (B, T_m, H, W)


def overlay(frame: np.ndarray, mask: np.ndarray, color=PURPLE_RGB, alpha: float = 0.75) -> np.ndarray:
    """Tint `frame` (uint8 (H, W, 3) RGB) by `mask` ((h, w) in [0, 1], resized to the frame)."""
    h, w = frame.shape[:2]
    m: np.ndarray = np.asarray(mask, dtype=np.float32)
    if m.shape != (h, w):
        m = cv2.resize(m, (w, h), interpolation=cv2.INTER_LINEAR)
    a = (alpha * np.clip(m, 0.0, 1.0))[..., None]
    out = frame.astype(np.float32) * (1.0 - a) + np.asarray(color, np.float32) * a
    return np.clip(out + 0.5, 0, 255).astype(np.uint8)


def _label(image: np.ndarray, text: str) -> np.ndarray:
    image = image.copy()
    cv2.putText(image, text, (3, 12), cv2.FONT_HERSHEY_SIMPLEX, 0.38, (255, 255, 255), 1, cv2.LINE_AA)
    return image


def _write_png(path: Path, rgb: np.ndarray) -> None:
    if not cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)):
        raise OSError(f"could not write {path}")


def render_saliency(checkpoints: list, data_dir, out_dir, frames: int = 6, seed: int = 0, device: str = "cpu") -> dict:
    """Overlay each policy's VisualBackProp mask on the same dataset frames.

    Writes out_dir/<label>_frame<index>.png per policy and frame, and out_dir/grid.png
    (rows: frames; columns: the camera frame, then each policy). Returns
    {"frames": [...], "files": [...], "grid": path}.
    """

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    models = [load_model(p, device=device)[0] for p in checkpoints]
    labels = [m.config.arch for m in models]
    labels = [f"{name}-{i}" if labels.count(name) > 1 else name for i, name in enumerate(labels)]
    ds = open_dataset(data_dir)  # native camera size
    span = max(m.config.span for m in models)
    ends = ds.windows(span, 1, gated_only=True)
    if len(ends) == 0:
        raise ValueError(f"{data_dir}: no gated frame has {span} frames of history")
    pick = np.sort(np.random.default_rng(seed).choice(ends, size=min(frames, len(ends)), replace=False))
    images = ds.images
    assert images is not None  # open_dataset loads the images unless told not to
    files, rows = [], []
    for idx in pick:
        frame = images[idx]
        row = [_label(frame, f"frame {int(idx)}")]
        for model, label in zip(models, labels):
            c = model.config
            stack = ds.stack(np.array([idx]), c.n_frames, c.frame_stride)[0]  # (T, H, W, 3)
            small = np.stack([prepare_frame(f, c.input_size, c.crop) for f in stack])[None]  # (1, T, S, S, 3)
            mask = visual_backprop(model, small)[0, -1].numpy()  # newest frame
            # The mask covers what the network saw: the crop, shown at the frame's size.
            image = overlay(prepare_frame(frame, frame.shape[0], c.crop), mask)
            path = out / f"{label}_frame{int(idx)}.png"
            _write_png(path, image)
            files.append(str(path))
            row.append(_label(image, label))
        rows.append(np.concatenate(row, axis=1))
    grid = np.concatenate(rows, axis=0)
    _write_png(out / "grid.png", grid)
    return {"frames": [int(i) for i in pick], "files": files, "grid": str(out / "grid.png")}
