"""Training and inference speed of the three policies (default preset), and of the data loader.

Figures per architecture: training samples/s (batch 64, augmented, AdamW step
included), batch-1 closed-loop latency of `DrivingPolicy.act` on a 160 x 160 camera
frame (resize included), and the loader's samples/s on an in-memory synthetic
dataset with the same stacks and augmentation. The loader must outpace training
by at least 3x, so the ratio is reported too.
"""

from __future__ import annotations

import time
from collections.abc import Iterator

import numpy as np
import torch

from rc_testbed.bench import Figure
from rc_testbed.policy.arrays import synthetic_arrays
from rc_testbed.policy.config import ARCHS, CAMERA_SIZE_PX, preset
from rc_testbed.policy.inference import DrivingPolicy
from rc_testbed.policy.loader import WindowLoader
from rc_testbed.policy.models import build, policy_loss

BATCH = 64
TRAIN_THREADS = 2  # the project's machines have 2 cores
INFER_THREADS = 1  # batch-1 convs this small gain nothing from a second thread (measured)


def _rate(step, budget_s: float, min_steps: int = 2) -> float:
    """Calls of `step` per second, after one warm-up call."""
    step()
    n, start = 0, time.perf_counter()
    while n < min_steps or time.perf_counter() - start < budget_s:
        step()
        n += 1
    return n / (time.perf_counter() - start)


def run(quick: bool = False) -> list[Figure]:
    budget = 0.7 if quick else 2.5
    threads_before = torch.get_num_threads()
    figures: list[Figure] = []
    ds = synthetic_arrays(episodes=4, frames=400, image_size=preset("cnn3d").input_size, seed=0)
    try:
        for arch in ARCHS:
            config = preset(arch)
            loader = WindowLoader(
                ds,
                ds.windows(config.span),
                config.n_frames,
                config.frame_stride,
                BATCH,
                shuffle=True,
                augment=True,
                seed=0,
            )
            batches: Iterator[tuple[torch.Tensor, torch.Tensor]] = iter(())

            def next_batch():
                nonlocal batches
                try:
                    return next(batches)
                except StopIteration:
                    batches = loader.epoch(0)
                    return next(batches)

            torch.set_num_threads(TRAIN_THREADS)
            loader_rate = BATCH * _rate(next_batch, budget / 3)
            torch.manual_seed(0)
            model = build(config)
            opt = torch.optim.AdamW(model.parameters(), lr=1e-3)
            pixels, labels = next_batch()

            def train_step():
                loss, _ = policy_loss(model(pixels), labels)
                opt.zero_grad(set_to_none=True)
                loss.backward()
                opt.step()

            train_rate = BATCH * _rate(train_step, budget)
            torch.set_num_threads(INFER_THREADS)
            policy = DrivingPolicy(build(config))
            frames = np.random.default_rng(0).integers(0, 256, (8, CAMERA_SIZE_PX, CAMERA_SIZE_PX, 3), dtype=np.uint8)
            k = iter(range(10**9))
            latency_ms = 1000.0 / _rate(lambda: policy.act(frames[next(k) % 8]), budget / 2, min_steps=10)
            size = f"{config.input_size} px, {config.n_frames} frame(s)"
            figures += [
                Figure(
                    f"training.{arch}.train_samples_per_s",
                    train_rate,
                    "samples/s",
                    f"default preset ({size}), batch {BATCH}, {TRAIN_THREADS} threads, CPU",
                ),
                Figure(
                    f"training.{arch}.infer_latency_ms",
                    latency_ms,
                    "ms",
                    f"DrivingPolicy.act, batch 1, 160x160 camera frame, {INFER_THREADS} thread",
                ),
                Figure(
                    f"training.{arch}.loader_samples_per_s",
                    loader_rate,
                    "samples/s",
                    f"in-memory uint8 stacks + augmentation, batch {BATCH}",
                ),
                Figure(f"training.{arch}.loader_to_training_ratio", loader_rate / train_rate, "x", "must be >= 3"),
            ]
    finally:
        torch.set_num_threads(threads_before)
    return figures
