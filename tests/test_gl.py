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
        capture_output=True, text=True, timeout=120,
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
