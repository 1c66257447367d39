"""Closed-loop driving with a trained policy: the frame queue lives here, not in the network.

    policy = DrivingPolicy.from_checkpoint("runs/cnn3d/best.pt")
    policy.reset()                         # at every episode start
    steering, throttle = policy.act(frame) # frame: uint8 (160, 160, 3), once per dataset frame

`rc-testbed bench --only training` measures the latency of `act` per network.

`act` must be called once per dataset frame period (25 Hz in the paper's data),
because `frame_stride` counts dataset frames. At the first call after `reset` the
queue is filled with copies of that first frame, so the first command comes at
once rather than after `span` frames.
"""

from __future__ import annotations

import os
from collections import deque
from pathlib import Path

import numpy as np
import torch

from rc_testbed.data.view import prepare_frame
from rc_testbed.policy.checkpoint import load_model
from rc_testbed.policy.config import PolicyConfig
from rc_testbed.policy.layers import PolicyNetwork


class DrivingPolicy:
    """A stateless network plus the queue of the last `span` preprocessed frames."""

    def __init__(self, model: PolicyNetwork, device: str | torch.device = "cpu", num_threads: int | None = 1):
        if num_threads:
            torch.set_num_threads(num_threads)
        self.device = torch.device(device)
        self.model = model.to(self.device).eval()
        self.config: PolicyConfig = model.config
        self._queue: deque[np.ndarray] = deque(maxlen=self.config.span)

    @classmethod
    def from_checkpoint(
        cls, path: str | Path, device: str | torch.device = "cpu", num_threads: int | None = 1
    ) -> DrivingPolicy:
        """Load a checkpoint written by `rc_testbed.policy.train` (weights_only=True).

        num_threads: torch's (process-wide) CPU thread count, or None to leave it.
        One thread is the default: a batch-1 forward of these small networks gains
        nothing from a second thread, and on a loaded 2-core machine two threads
        were measured 30-60x slower (about 80-130 ms instead of 1-4 ms per act).
        """
        model, _ = load_model(path, device=device)
        return cls(model, device=device, num_threads=num_threads)

    @property
    def n_frames(self) -> int:
        return self.config.n_frames

    @property
    def frame_stride(self) -> int:
        return self.config.frame_stride

    def reset(self) -> None:
        """Forget all frames (call at every episode start)."""
        self._queue.clear()

    def frame_stack(self) -> np.ndarray:
        """uint8 (n_frames, S, S, 3): what the network would see now, oldest first."""
        if not self._queue:
            raise RuntimeError("no frame yet: call act() first")
        span, stride = self.config.span, self.config.frame_stride
        return np.stack([self._queue[i] for i in range(0, span, stride)])

    def observe(self, image: np.ndarray) -> None:
        """Push one camera frame (uint8 (H, W, 3)) into the queue without acting."""
        image = np.asarray(image)
        if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
            raise ValueError(f"expected a uint8 (H, W, 3) camera frame, got {image.dtype} {image.shape}")
        frame = prepare_frame(image, self.config.input_size, self.config.crop)
        if not self._queue:
            self._queue.extend([frame] * self.config.span)
        else:
            self._queue.append(frame)

    @torch.inference_mode()
    def act(self, image: np.ndarray) -> np.ndarray:
        """One control step: frame uint8 (H, W, 3) -> float32 (2,) [steering, throttle] in [-1, 1]."""
        self.observe(image)
        pixels = torch.from_numpy(self.frame_stack())[None].to(self.device)  # (1, T, S, S, 3) uint8
        out = self.model(pixels)[0].float().cpu().numpy()
        return np.clip(out, -1.0, 1.0).astype(np.float32)


_LOADED: dict[tuple, DrivingPolicy] = {}  # the network this process loaded last


def cached_driving_policy(path: str | Path, device: str = "cpu") -> DrivingPolicy:
    """`DrivingPolicy.from_checkpoint`, loaded once per process (worker processes reuse it across jobs).

    Keyed by the file's identity (path, modification time, size), so a retrained
    RUN/best.pt is loaded again. Only the last network is kept: a worker drives one.
    Its frame queue is per episode: callers `reset()` it.
    """
    stat = os.stat(path)
    key = (os.path.abspath(path), str(device), stat.st_mtime_ns, stat.st_size)
    if key not in _LOADED:
        _LOADED.clear()
        _LOADED[key] = DrivingPolicy.from_checkpoint(path, device=device)
    return _LOADED[key]
