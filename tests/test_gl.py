"""rc_testbed.gl: back-end detection, install help, quality presets."""

from __future__ import annotations

import copy
import subprocess
import sys

import mujoco
import numpy as np
import pytest

import rc_testbed  # noqa: F401
from rc_testbed import gl
from rc_testbed.fisheye.demo_scene import build_demo_scene


def test_software_renderer_strings():
    assert gl.is_software_renderer("llvmpipe (LLVM 15.0.6, 256 bits)")
    assert gl.is_software_renderer("softpipe")
    assert gl.is_software_renderer("Mesa X11 swrast")
    assert not gl.is_software_renderer("NVIDIA GeForce RTX 4090/PCIe/SSE2")
    assert not gl.is_software_renderer("AMD Radeon RX 7900 XTX (radeonsi, navi31, LLVM 17.0.6)")


@pytest.mark.render
def test_backend_info_reports_this_machine():
    info = gl.backend_info()
    assert info.backend == gl.backend_name()
    assert info.renderer and info.renderer != "unknown"
    assert info.software == gl.is_software_renderer(info.renderer)
    assert info.mujoco_version == mujoco.__version__
    assert info.renderer in info.summary()


def test_unusable_backend_raises_install_help():
    # A child process, so the failed back end does not touch this one's GL state.
    code = (
        "import rc_testbed, rc_testbed.gl as gl\n"
        "try:\n    gl.backend_info()\nexcept gl.GLUnavailableError as e:\n    print(e)\n"
    )
    env = {"MUJOCO_GL": "glfw", "PATH": "/usr/bin:/bin"}  # no DISPLAY: GLFW cannot start
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60)
    assert "libegl1" in out.stdout and "libgl1-mesa-dri" in out.stdout
    assert "MUJOCO_GL=egl" in out.stdout and "libEGL_nvidia" in out.stdout


def test_unknown_quality_is_rejected():
    with pytest.raises(ValueError, match="fast"):
        gl.get_quality("ultra")


def test_apply_render_quality_edits_the_model():
    model = build_demo_scene()
    assert model.light_castshadow.any() and model.mat_reflectance.any()
    fast = gl.apply_render_quality(copy.copy(model), "fast")
    assert not fast.light_castshadow.any() and not fast.mat_reflectance.any()
    assert fast.vis.quality.offsamples == 0
    good = gl.apply_render_quality(copy.copy(model), "quality")
    assert good.vis.quality.offsamples == 4 and good.light_castshadow.any()


@pytest.mark.render
def test_quality_changes_the_image():
    # Shadows on must darken some floor pixels that "fast" leaves lit.
    from rc_testbed.fisheye import FisheyeLens, FisheyeRenderer

    model = build_demo_scene()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    images = {}
    for q in ("fast", "quality"):
        with FisheyeRenderer(model, ["car1/fisheye"], lens=FisheyeLens(size=64), quality=q) as cam:
            images[q] = cam.render(data)[0].astype(int)
    assert np.abs(images["fast"] - images["quality"]).max() > 30


@pytest.mark.render
@pytest.mark.slow
def test_doctor_prints_backend_and_speeds():
    out = subprocess.run(
        [sys.executable, "-m", "rc_testbed", "doctor", "--seconds", "0.2"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 0, out.stderr
    for key in ("MUJOCO_GL back end", "GL renderer", "hardware", "mujoco version", "fisheye 185 deg", "pinhole"):
        assert key in out.stdout


def test_doctor_fails_without_a_backend():
    env = {"MUJOCO_GL": "glfw", "PATH": "/usr/bin:/bin"}
    out = subprocess.run(
        [sys.executable, "-m", "rc_testbed", "doctor"], env=env, capture_output=True, text=True, timeout=60
    )
    assert out.returncode != 0 and "libegl1" in out.stderr


def _child(code: str, **env_changes) -> str:
    import os

    env = {k: v for k, v in os.environ.items() if k != "LP_NUM_THREADS"}
    env.update(env_changes)
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return out.stdout.strip()


def test_import_defaults_llvmpipe_to_the_calling_thread_unless_the_user_chose():
    code = "import os, rc_testbed; print(os.environ['LP_NUM_THREADS'])"
    assert _child(code) == "0"
    assert _child(code, LP_NUM_THREADS="3") == "3"
    info = gl.BackendInfo("egl", "Mesa", "llvmpipe", "4.5", True, mujoco.__version__, llvmpipe_threads="0")
    assert "LP_NUM_THREADS=0" in info.summary()
    assert "one raster thread per core" in gl.describe_llvmpipe_threads("")


@pytest.mark.render
def test_llvmpipe_threads_never_change_the_image(tmp_path):
    # The setting is about speed only: a threaded llvmpipe draws the same pixels.
    code = (
        "import sys, mujoco, numpy as np, rc_testbed\n"
        "from rc_testbed.fisheye import FisheyeRenderer\n"
        "from rc_testbed.fisheye.demo_scene import MOUNTS, build_demo_scene\n"
        "m = build_demo_scene(); d = mujoco.MjData(m); mujoco.mj_forward(m, d)\n"
        "with FisheyeRenderer(m, list(MOUNTS)) as cam: np.save(sys.argv[1], cam.render(d))\n"
    )
    for threads in ("0", "2"):
        _child(code.replace("sys.argv[1]", repr(str(tmp_path / f"lp{threads}.npy"))), LP_NUM_THREADS=threads)
    a, b = np.load(tmp_path / "lp0.npy"), np.load(tmp_path / "lp2.npy")
    assert a.std() > 10 and np.array_equal(a, b)


@pytest.mark.render
def test_offscreen_rgba_read_matches_mujocos_read_and_its_alpha_marks_what_was_drawn():
    # The fisheye paints its sky where alpha kept mjr_render's clear value, so that value and an
    # opaque geom's must differ, and the colour must be what mjr_readPixels reads.
    model = gl.apply_render_quality(build_demo_scene(), "fast")  # no MSAA: the read takes the buffer as drawn
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    width, height = 96, 64
    ctx = gl.create_context(width, height)
    try:
        con = gl.make_mjr_context(model)
        try:
            mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, con)
            scene = mujoco.MjvScene(model, maxgeom=100)
            scene.flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = 0
            camera = mujoco.MjvCamera()
            camera.type, camera.fixedcamid = mujoco.mjtCamera.mjCAMERA_FIXED, 0
            mujoco.mjv_updateScene(model, data, mujoco.MjvOption(), None, camera, mujoco.mjtCatBit.mjCAT_ALL, scene)
            rect = mujoco.MjrRect(0, 0, width, height)
            mujoco.mjr_render(rect, scene, con)
            rgb = np.empty((height, width, 3), np.uint8)
            depth = np.empty((height, width), np.float32)
            mujoco.mjr_readPixels(rgb, depth, rect, con)
            rgba = np.empty((height, width, 4), np.uint8)
            gl.read_offscreen_rgba(con, rgba)
            np.testing.assert_array_equal(rgba[..., :3], rgb)
            empty = depth >= 1.0
            assert 0.1 < empty.mean() < 0.9, "the view should hold both geometry and empty background"
            assert (rgba[..., 3][empty] == 0).all() and (rgba[..., 3][~empty] == 255).all()
            with pytest.raises(ValueError, match="C-contiguous"):
                gl.read_offscreen_rgba(con, rgba[..., :3])
            con.offSamples = 4
            with pytest.raises(ValueError, match="without MSAA"):
                gl.read_offscreen_rgba(con, rgba)
            con.offSamples = 0
        finally:
            con.free()
    finally:
        ctx.free()
