"""Fisheye rendering speed: one mount, two mounts, against a mujoco.Renderer pinhole.

All figures come from one run on one scene, so their ratio is meaningful on a
shared, noisy machine. Targets on the project's 2-core llvmpipe machines: one
185 deg 160x160 fisheye at most 2x one pinhole 160x160 frame; two mounts >= 50 fps.

The scene is the project's track scene (rc_testbed.world.scene) when it builds,
else the fisheye package's own two-car demo scene; the figure notes say which.
"""

from __future__ import annotations

import copy
import time

import mujoco
import numpy as np

from rc_testbed import gl
from rc_testbed.bench import Figure
from rc_testbed.fisheye import FisheyeLens, FisheyeRenderer
from rc_testbed.fisheye.demo_scene import MOUNTS, build_demo_scene


def bench_scene() -> tuple[mujoco.MjModel, mujoco.MjData, str]:
    """(model, data, label): the project's scene if available, else the demo scene."""
    try:
        from rc_testbed.world import scene as world_scene

        build = getattr(world_scene, "build_scene", None) or world_scene.build_model
        model = build()
        data = mujoco.MjData(model)
        if model.nkey:
            mujoco.mj_resetDataKeyframe(model, data, 0)
        mujoco.mj_forward(model, data)
        for name in MOUNTS:
            if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, name) < 0:
                raise ValueError(f"no camera {name}")
        return model, data, "world scene"
    except Exception:  # another module's scene is optional here; fall back to ours
        model = build_demo_scene()
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        return model, data, "demo scene"


def frames_per_second(render, seconds: float, warmup: int = 3) -> float:
    """Calls of `render()` per second over about `seconds` of wall time."""
    for _ in range(warmup):
        render()
    n, start = 0, time.perf_counter()
    while True:
        render()
        n += 1
        elapsed = time.perf_counter() - start
        if elapsed >= seconds and n >= 5:
            return n / elapsed


def pinhole_frame(model, data, camera: str, size_px: int, quality: str):
    """(render, close): one mujoco.Renderer frame at `camera`, with the same quality settings as the fisheye."""
    model = gl.apply_render_quality(copy.copy(model), quality)
    renderer = mujoco.Renderer(model, size_px, size_px)
    gl.apply_scene_quality(renderer.scene, quality)

    def frame():
        renderer.update_scene(data, camera)
        return renderer.render()

    return frame, renderer.close


def pinhole_fps(model, data, camera: str, size_px: int, quality: str, seconds: float) -> float:
    """mujoco.Renderer frames/s at `camera`, with the same quality settings as the fisheye."""
    frame, close = pinhole_frame(model, data, camera, size_px, quality)
    try:
        return frames_per_second(frame, seconds)
    finally:
        close()


def fisheye_fps(model, data, mounts, lens: FisheyeLens, quality: str, seconds: float) -> float:
    """FisheyeRenderer.render frames/s (each frame renders every mount)."""
    with FisheyeRenderer(model, list(mounts), lens=lens, quality=quality) as cam:
        return frames_per_second(lambda: cam.render(data), seconds)


def interleaved_fps(renders: dict, seconds: float, rounds: int = 7) -> dict:
    """Median frames/s of each render callable over `rounds` rounds that take turns.

    A shared machine's speed drifts over seconds; measuring each candidate in
    turn, many times, and taking medians keeps their ratio honest.
    """
    for render in renders.values():
        frames_per_second(render, 0.0, warmup=3)
    rates = {name: [] for name in renders}
    for _ in range(rounds):
        for name, render in renders.items():
            rates[name].append(frames_per_second(render, seconds / rounds, warmup=1))
    return {name: float(np.median(r)) for name, r in rates.items()}


def run(quick: bool = False) -> list[Figure]:
    seconds = 0.5 if quick else 3.0
    model, data, label = bench_scene()
    lens = FisheyeLens(size=160, fov_deg=185.0)
    note = f"{label}, 160x160, {gl.backend_info().summary()}"
    pin_frame, pin_close = pinhole_frame(model, data, MOUNTS[0], 160, "fast")
    with (
        FisheyeRenderer(model, MOUNTS[:1], lens=lens, quality="fast") as one_cam,
        FisheyeRenderer(model, MOUNTS[:1], lens=lens, quality="fast", sky="mujoco") as one_cam_mujoco_sky,
        FisheyeRenderer(model, list(MOUNTS), lens=lens, quality="fast") as two_cams,
    ):
        sky_mode = one_cam.sky_mode
        try:
            fps = interleaved_fps(
                {
                    "pin": pin_frame,
                    "one": lambda: one_cam.render(data),
                    "one_mujoco_sky": lambda: one_cam_mujoco_sky.render(data),
                    "two": lambda: two_cams.render(data),
                },
                seconds,
            )
        finally:
            pin_close()
    pin, one, two = fps["pin"], fps["one"], fps["two"]
    rounds = "medians of 7 interleaved rounds"
    figures = [
        Figure("fisheye.pinhole_fps", pin, "frames/s", f"mujoco.Renderer, quality=fast; {note}; {rounds}"),
        Figure("fisheye.one_mount_fps", one, "frames/s", f"185 deg, 5 cube faces, culled, sky={sky_mode}, quality=fast"),
        Figure("fisheye.one_mount_fps_mujoco_sky", fps["one_mujoco_sky"], "frames/s",
               "the same, MuJoCo drawing the sky on every face (the baseline of the sky table)"),
        Figure("fisheye.two_mounts_fps", two, "frames/s", "both mounts per frame; target >= 50"),
        Figure("fisheye.cost_ratio", pin / one, "x pinhole", "one fisheye frame / one pinhole frame; target <= 2"),
    ]
    if not quick:
        # Shadows + reflections + 4x MSAA: the "quality" preset, for the docstring of rc_testbed.gl.
        q_pin = pinhole_fps(model, data, MOUNTS[0], 160, "quality", seconds / 3)
        q_one = fisheye_fps(model, data, MOUNTS[:1], lens, "quality", seconds / 3)
        figures += [
            Figure("fisheye.pinhole_fps_quality", q_pin, "frames/s", "shadows, reflections, 4x MSAA"),
            Figure("fisheye.one_mount_fps_quality", q_one, "frames/s", "shadows, reflections, 4x MSAA (no culling)"),
        ]
    return figures
