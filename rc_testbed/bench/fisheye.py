"""Fisheye rendering speed: one mount, two mounts, against a mujoco.Renderer pinhole.

All figures come from one run on one scene, so their ratio is meaningful on a
shared, noisy machine. Targets on the project's 2-core llvmpipe machines: one
185 deg 160x160 fisheye at most 1.5x one pinhole 160x160 frame; two
mounts >= 50 fps.

On llvmpipe the run also measures the same figures in a child process with
llvmpipe's own threaded default (LP_NUM_THREADS = cores), the baseline of the
LP_NUM_THREADS=0 that `import rc_testbed` sets (see rc_testbed/__init__.py).

The scene is the project's track scene (rc_testbed.world.scene) when it builds,
else the fisheye package's own two-car demo scene; the figure notes say which.
"""

from __future__ import annotations

import copy
import json
import os
import subprocess
import sys
import time

import mujoco
import numpy as np

from rc_testbed import gl
from rc_testbed.bench import Figure
from rc_testbed.fisheye import FisheyeLens, FisheyeRenderer
from rc_testbed.fisheye.demo_scene import MOUNTS, build_demo_scene

BENCH_LENS = FisheyeLens(size=160, fov_deg=185.0)  # the paper's sensor; every figure here uses it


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
    rates: dict[str, list[float]] = {name: [] for name in renders}
    for _ in range(rounds):
        for name, render in renders.items():
            rates[name].append(frames_per_second(render, seconds / rounds, warmup=1))
    return {name: float(np.median(r)) for name, r in rates.items()}


def measure_core(model, data, seconds: float, lens: FisheyeLens = BENCH_LENS) -> dict:
    """Interleaved frames/s of the pinhole, one mount (table sky and MuJoCo's sky) and both mounts."""
    pin_frame, pin_close = pinhole_frame(model, data, MOUNTS[0], 160, "fast")
    with (
        FisheyeRenderer(model, MOUNTS[:1], lens=lens, quality="fast") as one_cam,
        FisheyeRenderer(model, MOUNTS[:1], lens=lens, quality="fast", sky="mujoco") as one_cam_mujoco_sky,
        FisheyeRenderer(model, list(MOUNTS), lens=lens, quality="fast") as two_cams,
    ):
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
        return {**fps, "sky_mode": one_cam.sky_mode}


def measure_core_with_llvmpipe_threads(seconds: float, threads: int) -> dict:
    """measure_core on the same scene in a child process with LP_NUM_THREADS=`threads`.

    LP_NUM_THREADS is read once per process, when GL starts, so the comparison
    with rc_testbed's default (0, set on import) needs a second process.
    """
    env = {**os.environ, "LP_NUM_THREADS": str(threads)}
    code = (
        "import json, sys; from rc_testbed.bench.fisheye import bench_scene, measure_core; "
        "model, data, _ = bench_scene(); print(json.dumps(measure_core(model, data, float(sys.argv[1]))))"
    )
    out = subprocess.run([sys.executable, "-c", code, str(seconds)], env=env, capture_output=True, text=True)
    if out.returncode != 0:
        raise RuntimeError(f"the threaded-llvmpipe baseline (child process) failed:\n{out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def run(quick: bool = False) -> list[Figure]:
    seconds = 0.5 if quick else 3.0
    model, data, label = bench_scene()
    fps = measure_core(model, data, seconds)
    info = gl.backend_info()
    note = f"{label}, 160x160, {info.summary()}"
    pin, one, two = fps["pin"], fps["one"], fps["two"]
    rounds = "medians of 7 interleaved rounds"
    figures = [
        Figure("fisheye.pinhole_fps", pin, "frames/s", f"mujoco.Renderer, quality=fast; {note}; {rounds}"),
        Figure(
            "fisheye.one_mount_fps",
            one,
            "frames/s",
            f"185 deg, 5 cube faces, culled, sky={fps['sky_mode']}, quality=fast",
        ),
        Figure(
            "fisheye.one_mount_fps_mujoco_sky",
            fps["one_mujoco_sky"],
            "frames/s",
            "the same, MuJoCo drawing the sky on every face (the baseline of the sky table)",
        ),
        Figure("fisheye.two_mounts_fps", two, "frames/s", "both mounts per frame; target >= 50"),
        Figure("fisheye.cost_ratio", pin / one, "x pinhole", "one fisheye frame / one pinhole frame; target <= 1.5"),
    ]
    if info.software and info.llvmpipe_threads.strip() == "0":
        # The baseline of rc_testbed's LP_NUM_THREADS=0: llvmpipe's own default, a raster thread per core.
        cores = os.cpu_count() or 1
        threaded = measure_core_with_llvmpipe_threads(seconds, cores)
        figures += [
            Figure(
                "fisheye.threaded.pinhole_fps",
                threaded["pin"],
                "frames/s",
                f"the same in a child process with LP_NUM_THREADS={cores} (llvmpipe's default), measured after",
            ),
            Figure("fisheye.threaded.one_mount_fps", threaded["one"], "frames/s", "ditto"),
            Figure("fisheye.threaded.two_mounts_fps", threaded["two"], "frames/s", "ditto"),
            Figure(
                "fisheye.threaded.cost_ratio", threaded["pin"] / threaded["one"], "x pinhole", "ditto, same child run"
            ),
            Figure(
                "fisheye.cost_ratio_vs_threaded_pinhole",
                threaded["pin"] / one,
                "x pinhole",
                "one fisheye frame (LP_NUM_THREADS=0, this run) / the pinhole at llvmpipe's default threads (child run)",
            ),
        ]
    if not quick:
        # Shadows + reflections + 4x MSAA: the "quality" preset, for the docstring of rc_testbed.gl.
        q_pin = pinhole_fps(model, data, MOUNTS[0], 160, "quality", seconds / 3)
        q_one = fisheye_fps(model, data, MOUNTS[:1], BENCH_LENS, "quality", seconds / 3)
        figures += [
            Figure("fisheye.pinhole_fps_quality", q_pin, "frames/s", "shadows, reflections, 4x MSAA"),
            Figure("fisheye.one_mount_fps_quality", q_one, "frames/s", "shadows, reflections, 4x MSAA (no culling)"),
        ]
    return figures
