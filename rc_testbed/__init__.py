"""rc_testbed: a MuJoCo testbed of 1/8-scale RC cars (OP-CAS reproduction).

Importing the package selects EGL as MuJoCo's OpenGL back end unless the user
already chose one, because every renderer in this project is headless.
"""

import importlib.util as _importlib_util
import os as _os

# MuJoCo reads MUJOCO_GL when its rendering module is first imported, so this
# must run before anything imports mujoco.Renderer or dm_control's renderer.
_os.environ.setdefault("MUJOCO_GL", "egl")
if _os.environ["MUJOCO_GL"] == "egl":
    _os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

# Mesa's llvmpipe (the software rasteriser CPU-only machines get) starts one raster
# thread per core; for this project's small frames handing each frame to them costs
# more than they give, and they compete with physics and torch. Measured on 2 cores
# (README, "Measured figures"): fisheye 160 px +30-50 % frames/s, pixel task steps
# +20-30 %, closed loop +5-10 %; a 640x480 pinhole frame -25 %. GPU drivers ignore it.
# Export LP_NUM_THREADS before starting Python to choose otherwise.
_os.environ.setdefault("LP_NUM_THREADS", "0")


def _preload_triton_before_gl() -> None:
    # PyTorch's CUDA wheels (what a plain `pip install torch` gives, GPU or not) bring
    # triton, which carries its own LLVM. Where Mesa renders (llvmpipe links the system
    # libLLVM), importing triton after the first GL context crashes the process
    # (SIGSEGV inside `import triton`, which torch does on its first optimizer or
    # compile). Importing it before any context is safe, so do that here, once, when
    # triton is installed and a GL back end that may be Mesa's is chosen; it costs
    # about 0.5 s of start-up and nothing on the CPU-only torch build (no triton).
    # RC_TESTBED_PRELOAD_TRITON=0 turns it off.
    if _os.environ.get("RC_TESTBED_PRELOAD_TRITON", "1") == "0":
        return
    if _os.environ.get("MUJOCO_GL") not in ("egl", "osmesa"):
        return
    if _importlib_util.find_spec("triton") is None:
        return
    try:
        import triton  # noqa: F401, PLC0415 - the point: before any GL context, and only if installed
    except Exception:  # a broken triton is torch's problem to report, not ours
        pass


_preload_triton_before_gl()

__version__ = "0.2.0"
