"""Evaluation videos: the ego's fisheye beside a chase view, as MP4 (imageio + ffmpeg)."""

from __future__ import annotations

import tempfile
from pathlib import Path

import cv2
import mujoco
import numpy as np

VIDEO_HEIGHT = 240


class FrameRecorder:
    """Per-step frame maker for `run_episode(video=...)`: fisheye | chase camera."""

    def __init__(self, env, chase_size=(VIDEO_HEIGHT, 320)):

        self._env = env
        self._renderer = mujoco.Renderer(env.physics.model.ptr, *chase_size)
        self._camera = env.physics.fleet.handles[0].chase_camera

    def __call__(self, env, observation) -> np.ndarray:
        self._renderer.update_scene(env.physics.data.ptr, self._camera)
        chase = self._renderer.render()
        fisheye = observation.get("fisheye")
        if fisheye is None:
            fisheye = np.zeros((VIDEO_HEIGHT, VIDEO_HEIGHT, 3), np.uint8)
        fisheye = cv2.resize(fisheye, (VIDEO_HEIGHT, VIDEO_HEIGHT), interpolation=cv2.INTER_LINEAR)
        return np.hstack([fisheye, chase])

    def close(self) -> None:
        self._renderer.close()


def encode_video(frames, fps: int = 25) -> bytes:
    """RGB frames as the bytes of an H.264 MP4 (encoded in a temporary folder of this machine)."""
    with tempfile.TemporaryDirectory(prefix="rc_testbed-video-") as folder:
        path = Path(folder) / "video.mp4"
        write_video(path, frames, fps)
        return path.read_bytes()


def write_video(path, frames, fps: int = 25) -> str:
    """Write RGB frames to an H.264 MP4; returns the path's name (results stay relocatable)."""
    import imageio.v2 as imageio  # noqa: PLC0415 - imageio (and its ffmpeg) only when a video is written

    path = Path(path)
    frames = [np.asarray(f) for f in frames]
    if not frames:
        raise ValueError("no frames to write")
    # Bound before `with`: the writer's __enter__ returns itself, but imageio's stub types it as the base class.
    writer = imageio.get_writer(path, fps=fps, codec="libx264", quality=7, macro_block_size=8)
    with writer:
        for frame in frames:
            writer.append_data(frame)
    return path.name
