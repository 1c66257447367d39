"""Load an rc_testbed LeRobot export with the real `lerobot` and check what it gives back.

Run it with a Python that has lerobot installed (not rc_testbed's: the two pin different
torch versions), offline:

    HF_HUB_OFFLINE=1 /work/lerobot-venv/bin/python tools/check_lerobot_export.py EXPORT_DIR
        [--video-backend torchcodec|pyav] [--expect FRAMES.npz] [--max-mae 2.0]

Checks: LeRobotDataset(repo_id="local/rc_testbed", root=EXPORT_DIR) loads; its episode and
frame counts are info.json's; the first and last item of several episodes have an image of
the right shape in [0, 1], a finite action in [-1, 1] and a finite 7-value state, their
episode's task and frame index; a 3-frame stack (delta_timestamps) decodes at the start of
an episode with the earlier frames padded. --expect compares the decoded images with the
source frames (an .npz with `index` int64 (N,) global frame indices and `images` uint8
(N, H, W, 3)): mean absolute error at most --max-mae levels (0 for a lossless export).
Prints one summary; exits 1 with the first failed check.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

os.environ.setdefault("HF_HUB_OFFLINE", "1")  # a local folder: never ask the Hub

VIDEO_KEY = "observation.images.fisheye"


class CheckFailed(Exception):
    pass


def check(condition: bool, message: str) -> None:
    if not condition:
        raise CheckFailed(message)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("export_dir", type=Path)
    parser.add_argument("--video-backend", default=None, help="lerobot's decoder (default: its own choice)")
    parser.add_argument("--expect", type=Path, default=None, help=".npz of source frames to compare with")
    parser.add_argument("--max-mae", type=float, default=2.0, help="largest mean absolute error allowed, levels")
    parser.add_argument("--episodes", type=int, default=4, help="episodes whose first and last items are read")
    args = parser.parse_args(argv)
    try:
        print(run(args))
    except CheckFailed as err:
        print(f"check_lerobot_export: FAILED: {err}", file=sys.stderr)
        return 1
    return 0


def run(args: argparse.Namespace) -> str:
    import lerobot
    import numpy as np
    import torch
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root = args.export_dir
    info = json.loads((root / "meta" / "info.json").read_text())
    ds = LeRobotDataset(repo_id="local/rc_testbed", root=root, video_backend=args.video_backend)
    check(ds.num_episodes == info["total_episodes"], f"num_episodes {ds.num_episodes} != {info['total_episodes']}")
    check(ds.num_frames == info["total_frames"] == len(ds), f"num_frames {ds.num_frames} != {info['total_frames']}")
    check(ds.fps == info["fps"] == 25, f"fps {ds.fps}")
    h, w, c = info["features"][VIDEO_KEY]["shape"]
    stats = ds.meta.stats
    check(tuple(np.shape(stats[VIDEO_KEY]["mean"])) == (3, 1, 1), "image stats are not per channel (3, 1, 1)")

    expected = None
    if args.expect is not None:
        npz = np.load(args.expect)
        expected = dict(zip(npz["index"].tolist(), npz["images"]))
    picks = np.unique(np.linspace(0, ds.num_episodes - 1, min(args.episodes, ds.num_episodes)).round().astype(int))
    errors, checked = [], 0
    lo, hi = 1.0, 0.0
    for e in picks.tolist():
        episode = ds.meta.episodes[e]
        task = episode["tasks"][0]
        for i in (episode["dataset_from_index"], episode["dataset_to_index"] - 1):
            item = ds[i]
            image = item[VIDEO_KEY]
            check(tuple(image.shape) == (c, h, w), f"item {i}: image shape {tuple(image.shape)} != {(c, h, w)}")
            check(image.dtype == torch.float32, f"item {i}: image dtype {image.dtype}")
            lo, hi = min(lo, float(image.min())), max(hi, float(image.max()))
            check(0.0 <= lo and hi <= 1.0, f"item {i}: image values outside [0, 1]")
            action, state = item["action"], item["observation.state"]
            check(tuple(action.shape) == (2,) and bool(torch.isfinite(action).all()), f"item {i}: action {action}")
            check(bool((action.abs() <= 1.0).all()), f"item {i}: action {action.tolist()} outside [-1, 1]")
            check(tuple(state.shape) == (7,) and bool(torch.isfinite(state).all()), f"item {i}: state {state}")
            check(int(item["episode_index"]) == e and item["task"] == task, f"item {i}: episode or task mismatch")
            frame = i - episode["dataset_from_index"]
            check(int(item["frame_index"]) == frame, f"item {i}: frame_index {int(item['frame_index'])} != {frame}")
            if expected is not None:
                decoded = (image.permute(1, 2, 0).numpy() * 255.0).round().astype(np.int16)
                errors.append(np.abs(decoded - expected[i].astype(np.int16)))
            checked += 1

    stacked = LeRobotDataset(
        repo_id="local/rc_testbed",
        root=root,
        video_backend=args.video_backend,
        delta_timestamps={VIDEO_KEY: [-2 / ds.fps, -1 / ds.fps, 0.0]},
    )
    last = ds.meta.episodes[ds.num_episodes - 1]
    item = stacked[last["dataset_from_index"] + 1]  # second frame of the last episode: one padded frame
    check(tuple(item[VIDEO_KEY].shape) == (3, c, h, w), f"frame stack shape {tuple(item[VIDEO_KEY].shape)}")
    check(item[f"{VIDEO_KEY}_is_pad"].tolist() == [True, False, False], "frame stack padding wrong")

    backend = getattr(ds, "video_backend", None) or getattr(ds, "_video_backend", "?")  # private from 0.5 on
    lines = [
        f"lerobot {getattr(lerobot, '__version__', '?')} (video backend {backend}): "
        f"{ds.num_episodes} episodes, {ds.num_frames} frames at {ds.fps} fps, {len(ds.meta.tasks)} tasks",
        f"checked {checked} items of {len(picks)} episodes: image {(c, h, w)} in [{lo:.3f}, {hi:.3f}], "
        "action (2,) in [-1, 1], state (7,), task and frame index as written; 3-frame stack decodes and pads",
    ]
    if errors:
        err = np.stack(errors)
        mae = float(err.mean())
        check(mae <= args.max_mae, f"decoded images differ from the source by {mae:.3f} levels > {args.max_mae}")
        lines.append(f"decoded vs source frames: mean abs error {mae:.3f} levels, max {int(err.max())}")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
