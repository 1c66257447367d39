"""A small valid dataset whose images encode their labels, for tests.

Each frame is dark noise with one bright vertical bar: the bar's column encodes
steering (left edge = -1, right edge = +1) and its brightness encodes throttle,
so a small CNN can learn the mapping and trainer tests can check that it does.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from rc_testbed.data import schema
from rc_testbed.data.writer import init_dataset, write_episode

if TYPE_CHECKING:
    from rc_testbed.atomic import StrPath

NUM_CARS = 2
NQ, NV = 14, 12  # two free-joint cars: 7 qpos and 6 qvel each
_PLAN_ITEMS = ("lap_solo", "overtake_straight_stationary", "recovery_oscillation")


def render_label_image(steering: float, throttle: float, size: int, rng: np.random.Generator) -> np.ndarray:
    """uint8 (size, size, 3): a bar at a steering-dependent column, throttle-dependent brightness."""
    img = rng.integers(0, 40, size=(size, size, 3), dtype=np.uint8)
    bar_w = max(2, size // 8)
    x0 = int(round((steering + 1.0) / 2.0 * (size - bar_w)))
    level = int(round(96 + 159 * (throttle + 1.0) / 2.0))  # 96..255, always above the noise
    img[:, x0 : x0 + bar_w, :] = level
    return img


def _smooth_walk(rng: np.random.Generator, n: int, lo: float, hi: float) -> np.ndarray:
    x: np.ndarray = np.cumsum(rng.normal(0.0, 0.15, n))
    x = np.convolve(x, np.ones(5) / 5, mode="same")
    x = np.asarray(lo + (hi - lo) * (np.tanh(x - x.mean()) + 1.0) / 2.0)
    return x.astype(np.float32)


def synthetic_car(rng: np.random.Generator, frames: int, image_size: int, t0_s: float = 0.0) -> dict[str, np.ndarray]:
    """One car's columns, valid under the schema, with 1-3 segments and mixed gate/mode."""
    steering = _smooth_walk(rng, frames, -1.0, 1.0)
    throttle = _smooth_walk(rng, frames, -0.2, 1.0)
    n_cuts = int(rng.integers(0, 3))
    cuts = np.sort(rng.choice(np.arange(1, frames), size=min(n_cuts, frames - 1), replace=False))
    segment = np.zeros(frames, dtype=np.int32)
    for k in cuts:
        segment[k:] += 1
    mode = rng.choice(np.array(list(schema.MODE_CODES.values()), dtype=np.uint8), size=frames)
    noise = rng.normal(0.0, 0.1, (2, frames)).astype(np.float32)
    return {
        "images": np.stack([render_label_image(s, t, image_size, rng) for s, t in zip(steering, throttle)]),
        "steering": steering,
        "throttle": throttle,
        "executed_steering": np.clip(steering + noise[0], -1, 1).astype(np.float32),
        "executed_throttle": np.clip(throttle + noise[1], -1, 1).astype(np.float32),
        "gate": rng.random(frames) < 0.7,
        "mode": mode,
        "segment": segment,
        "time_s": t0_s + np.arange(frames, dtype=np.float64) / schema.FRAME_RATE_HZ,
        "speed_mps": (3.0 + 3.0 * throttle).astype(np.float32),
        "pose": rng.normal(0.0, 1.0, (frames, 3)).astype(np.float32),
        "track": rng.normal(0.0, 0.2, (frames, 3)).astype(np.float32),
    }


def synthetic_episode(
    rng: np.random.Generator, index: int, frames: int, image_size: int
) -> tuple[list[dict[str, np.ndarray]], dict[str, np.ndarray], dict[str, Any]]:
    """(cars, state, attrs) of one synthetic episode, ready for write_episode."""
    cars = [synthetic_car(rng, frames, image_size) for _ in range(NUM_CARS)]
    state = {
        "qpos": rng.normal(0.0, 1.0, (frames, NQ)),
        "qvel": rng.normal(0.0, 1.0, (frames, NV)),
        "time_s": np.arange(frames, dtype=np.float64) / schema.FRAME_RATE_HZ,
    }
    attrs = {
        "seed": int(index),
        "plan_item": _PLAN_ITEMS[index % len(_PLAN_ITEMS)],
        "config": {"synthetic": True, "image_size": image_size},
        "fisheye": {
            "model": "equidistant",
            "f_px": image_size * 49.553 / 160.0,
            "cx_px": image_size / 2.0,
            "cy_px": image_size / 2.0,
            "fov_deg": 185.0,
        },
    }
    return cars, state, attrs


def make_synthetic_dataset(
    dataset_dir: StrPath, episodes: int = 3, frames: int = 50, image_size: int = 32, seed: int = 0
) -> Path:
    """Write a small valid dataset (2 cars per episode) to `dataset_dir`; returns its path."""
    root = Path(dataset_dir)
    init_dataset(
        root,
        {"config": {"synthetic": True, "episodes": episodes, "frames": frames, "image_size": image_size}, "seed": seed},
    )
    rng = np.random.default_rng(seed)
    for e in range(episodes):
        cars, state, attrs = synthetic_episode(rng, e, frames, image_size)
        write_episode(root, e, cars, state, attrs, overwrite=True)
    return root
