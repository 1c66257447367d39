"""What part of the camera frame a policy sees: an optional crop, then a resize to the input side.

Pure functions shared by the data reader (training) and the policy (deployment),
so both feed the network identical pixels. Numpy and OpenCV only: the data layer
uses them without importing torch.

A crop is (top, bottom, left, right) as fractions of the frame's height and width;
policies see the whole frame by default, as in the paper. Why a crop exists: the
185 degree fisheye spreads the world over its whole circle, so down-sampling the
160 px frame to 80 px leaves a car 4 m ahead about 2 px wide. FORWARD_CROP keeps
the central 80 x 80 px (about +-46 degrees around the optical axis, horizon one
fifth from the top) at native resolution. Measured (README, Results): on the same
data it overtook no better and kept lanes worse than the whole frame, which shows
the near-field lane lines the crop cuts away.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING

import cv2
import numpy as np

if TYPE_CHECKING:
    from typing_extensions import TypeIs  # typing.TypeIs is Python 3.13+

FULL_FRAME = (0.0, 1.0, 0.0, 1.0)
FORWARD_CROP = (0.4, 0.9, 0.25, 0.75)


def validate_crop(crop: Iterable[float]) -> tuple[float, float, float, float]:
    top, bottom, left, right = (float(v) for v in crop)
    if not (0.0 <= top < bottom <= 1.0 and 0.0 <= left < right <= 1.0):
        raise ValueError(
            f"crop must be (top, bottom, left, right) fractions with top < bottom, left < right, got {crop}"
        )
    return top, bottom, left, right


def crop_box(height: int, width: int, crop: Iterable[float]) -> tuple[int, int, int, int]:
    """Pixel rows [r0, r1) and columns [c0, c1) of `crop` in a height x width frame."""
    top, bottom, left, right = validate_crop(crop)
    r0, r1 = int(round(top * height)), int(round(bottom * height))
    c0, c1 = int(round(left * width)), int(round(right * width))
    return r0, max(r1, r0 + 1), c0, max(c1, c0 + 1)


def is_side(size: int | Sequence[int]) -> TypeIs[int]:
    """True when `size` is one side length (an int, numpy integers included), not a (height, width) pair."""
    return np.isscalar(size)


def prepare_frames(images: np.ndarray, size: int | Sequence[int], crop: Sequence[float] = FULL_FRAME) -> np.ndarray:
    """uint8 (..., H, W, 3) -> uint8 (..., h, w, 3): crop, then cv2.INTER_AREA resize.

    `size` is an int (square) or (h, w). Returns a view of `images` when nothing
    needs resampling, so callers that copy the result anyway pay for one copy only.
    """
    h, w = (size, size) if is_side(size) else (int(size[0]), int(size[1]))
    if tuple(crop) != FULL_FRAME:
        r0, r1, c0, c1 = crop_box(images.shape[-3], images.shape[-2], crop)
        images = images[..., r0:r1, c0:c1, :]
    if images.shape[-3:-1] == (h, w):
        return images
    flat = images.reshape(-1, *images.shape[-3:])
    # INTER_AREA averages source pixels: the right filter for down-sampling.
    resized = np.stack([cv2.resize(im, (w, h), interpolation=cv2.INTER_AREA) for im in flat])
    return resized.reshape(*images.shape[:-3], h, w, 3)


def prepare_frame(image: np.ndarray, size: int, crop: Sequence[float] = FULL_FRAME) -> np.ndarray:
    """uint8 (H, W, 3) -> contiguous uint8 (size, size, 3): prepare_frames for one frame."""
    return np.ascontiguousarray(prepare_frames(image, size, crop))


def loading_view(
    image_size: int | Sequence[int] | None, crop: Sequence[float]
) -> tuple[tuple[int, ...] | None, tuple[float, ...]]:
    """(frame size, crop) a reader loads at: None keeps the stored size; a crop needs a size to resize it to."""
    size: tuple[int, ...] | None = None
    if image_size is not None:
        size = (int(image_size), int(image_size)) if is_side(image_size) else tuple(int(s) for s in image_size)
    checked = tuple(float(v) for v in validate_crop(crop))
    if checked != FULL_FRAME and size is None:
        raise ValueError("crop needs an image_size to resize the crop to")
    return size, checked
