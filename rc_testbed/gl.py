"""OpenGL back end: which one MuJoCo uses, whether it is a GPU, and render quality presets.

MuJoCo picks its headless back end from MUJOCO_GL when its rendering module is
first imported (`import rc_testbed` defaults it to "egl"). On machines without a
GPU, Mesa's llvmpipe serves EGL in software; it works but is 10-100x slower than a
GPU, so `backend_info()` says which one you got and `rc-testbed doctor` prints it.
`import rc_testbed` also defaults LP_NUM_THREADS to 0 (llvmpipe rasterises on the
calling thread: faster for this project's small frames; rc_testbed/__init__.py).

Render quality presets: "fast" (the default) turns shadows, reflections and
multisampling down, because on llvmpipe shadows and reflections dominate the cost
(every cube face of a fisheye redoes those passes); "quality" restores them for
GPUs. What each costs is measured by `rc-testbed bench --only fisheye`; the README's
"Measured figures" and design notes give the numbers.
"""

from __future__ import annotations

import ctypes
import os
from dataclasses import dataclass
from typing import Protocol

import mujoco
import numpy as np

SOFTWARE_RENDERERS = ("llvmpipe", "softpipe", "swrast", "software rasterizer", "swiftshader", "lavapipe")

INSTALL_HELP = """\
No OpenGL back end could start (MUJOCO_GL={backend!r}): {reason}

Headless rendering needs an EGL (or OSMesa/GLFW) OpenGL driver:
  Debian/Ubuntu, CPU only (Mesa llvmpipe, slow but works):
      sudo apt-get install libegl1 libgl1 libgles2 libegl-mesa0 libgl1-mesa-dri
  NVIDIA GPU: install the NVIDIA driver, which provides libEGL_nvidia.so
      (e.g. apt-get install libnvidia-gl-<version>); check with `nvidia-smi`.
Then choose the back end before starting Python:
      MUJOCO_GL=egl     headless, GPU or Mesa (the default of rc_testbed)
      MUJOCO_GL=glfw    needs a display (X11/Wayland, or xvfb-run)
      MUJOCO_GL=osmesa  old Mesa software rendering (removed in Mesa >= 25.1)
Run `rc-testbed doctor` to check again."""


class GLUnavailableError(RuntimeError):
    """No OpenGL context could be created; the message says what to install."""


class OpenGLContext(Protocol):
    """What this project uses of mujoco's GLContext classes (egl, osmesa, glfw)."""

    def make_current(self) -> None: ...

    def free(self) -> None: ...


@dataclass(frozen=True)
class BackendInfo:
    """What renders this process's frames."""

    backend: str  # MUJOCO_GL value in effect
    vendor: str  # GL_VENDOR
    renderer: str  # GL_RENDERER, e.g. "llvmpipe (LLVM 15.0.6, 256 bits)"
    version: str  # GL_VERSION
    software: bool  # True for CPU rasterisers (llvmpipe, softpipe, swrast)
    mujoco_version: str
    llvmpipe_threads: str = ""  # LP_NUM_THREADS when the process started GL ("" = llvmpipe's default)

    def summary(self) -> str:
        kind = "software (CPU)" if self.software else "GPU"
        threads = f", LP_NUM_THREADS={self.llvmpipe_threads}" if self.software and self.llvmpipe_threads else ""
        return f"{self.backend}: {self.renderer} [{kind}{threads}], OpenGL {self.version}"


def backend_name() -> str:
    """The MUJOCO_GL back end this process uses ("egl", "glfw", "osmesa", ...)."""
    return os.environ.get("MUJOCO_GL", "glfw").strip().lower() or "glfw"


def is_software_renderer(renderer: str) -> bool:
    """True when a GL_RENDERER string names a CPU rasteriser."""
    r = renderer.lower()
    return any(name in r for name in SOFTWARE_RENDERERS)


def _context_class(backend: str):
    # Chosen here from MUJOCO_GL rather than taken from mujoco's gl_context module,
    # which froze its choice when mujoco was first imported: a script that imports
    # mujoco before rc_testbed would otherwise silently get GLFW, which fails headless.
    if backend == "egl":
        os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
        from mujoco.egl import GLContext  # noqa: PLC0415 - only the chosen back end can be imported
    elif backend == "osmesa":
        os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
        from mujoco.osmesa import GLContext  # noqa: PLC0415 - only the chosen back end can be imported
    elif backend in ("glfw", "glx", "", "1", "on", "true", "enable", "enabled"):
        from mujoco.glfw import GLContext  # noqa: PLC0415 - only the chosen back end can be imported
    else:
        raise GLUnavailableError(INSTALL_HELP.format(backend=backend, reason="unknown MUJOCO_GL value"))
    return GLContext


def create_context(width_px: int = 64, height_px: int = 64) -> OpenGLContext:
    """A current OpenGL context of the MUJOCO_GL back end; raises GLUnavailableError with install help."""
    backend = backend_name()
    try:
        ctx = _context_class(backend)(width_px, height_px)
        ctx.make_current()
    except GLUnavailableError:
        raise
    except Exception as err:  # EGL/GLFW/OSMesa raise many unrelated types here
        raise GLUnavailableError(INSTALL_HELP.format(backend=backend, reason=f"{type(err).__name__}: {err}")) from err
    if backend != "egl" and backend != "osmesa" and not getattr(ctx, "_context", True):
        # GLFW only warns when it cannot open a window (no DISPLAY) and returns no context.
        ctx.free()
        raise GLUnavailableError(INSTALL_HELP.format(backend=backend, reason="GLFW could not open a window"))
    return ctx


def make_mjr_context(model: mujoco.MjModel, font_scale: int = mujoco.mjtFontScale.mjFONTSCALE_100) -> mujoco.MjrContext:
    """mujoco.MjrContext for the current GL context, with MuJoCo's fatal error made readable."""
    try:
        return mujoco.MjrContext(model, font_scale)
    except mujoco.FatalError as err:
        raise GLUnavailableError(INSTALL_HELP.format(backend=backend_name(), reason=str(err))) from err


def _gl_strings() -> tuple[str, str, str]:
    # PyOpenGL ships with MuJoCo's EGL/OSMesa back ends and binds to the current context.
    from OpenGL import GL  # noqa: PLC0415 - PyOpenGL binds to the back end (PYOPENGL_PLATFORM) at import

    def get(name) -> str:
        value = GL.glGetString(name)
        return value.decode(errors="replace") if value else "unknown"

    return get(GL.GL_VENDOR), get(GL.GL_RENDERER), get(GL.GL_VERSION)


def backend_info() -> BackendInfo:
    """Start a throwaway context and report what it runs on; raises GLUnavailableError."""
    ctx = create_context()
    try:
        vendor, renderer, version = _gl_strings()
    finally:
        ctx.free()
    return BackendInfo(
        backend=backend_name(),
        vendor=vendor,
        renderer=renderer,
        version=version,
        software=is_software_renderer(renderer),
        mujoco_version=mujoco.__version__,
        llvmpipe_threads=os.environ.get("LP_NUM_THREADS", ""),
    )


def describe_llvmpipe_threads(value: str) -> str:
    """What an LP_NUM_THREADS value means, for `rc-testbed doctor`."""
    if not value:
        return "llvmpipe's default (one raster thread per core)"
    if value.strip() == "0":
        return "0: rasterise on the calling thread (rc_testbed's default; faster for small frames)"
    return f"{value}: raster threads"


@dataclass(frozen=True)
class RenderQuality:
    """Rendering settings that trade looks for speed (scene flags and context sizes)."""

    name: str
    shadows: bool
    reflections: bool
    offsamples: int  # MSAA samples of the offscreen buffer (0 = off)
    shadowsize_px: int  # shadow map size
    fog: bool = False  # fog depends on eye-space depth, so it would show cube-face seams
    haze: bool = False
    numslices: int = 12  # tessellation of round geoms (tyres): 28 doubles llvmpipe's cost per face
    numstacks: int = 6


QUALITIES = {
    # llvmpipe: a shadow pass per light and 4x MSAA dominate software rendering.
    "fast": RenderQuality("fast", shadows=False, reflections=False, offsamples=0, shadowsize_px=1024),
    # GPUs: shadows and reflections cost well under a millisecond.
    "quality": RenderQuality(
        "quality", shadows=True, reflections=True, offsamples=4, shadowsize_px=4096, numslices=28, numstacks=16
    ),
}


def get_quality(quality: str | RenderQuality) -> RenderQuality:
    if isinstance(quality, RenderQuality):
        return quality
    try:
        return QUALITIES[quality]
    except KeyError:
        raise ValueError(f"unknown render quality {quality!r}; choose from {sorted(QUALITIES)}") from None


def apply_scene_quality(scene: mujoco.MjvScene, quality: str | RenderQuality) -> None:
    """Set an MjvScene's effect flags for `quality` (the model is left alone)."""
    q = get_quality(quality)
    scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = q.shadows
    scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = q.reflections
    scene.flags[mujoco.mjtRndFlag.mjRND_FOG] = q.fog
    scene.flags[mujoco.mjtRndFlag.mjRND_HAZE] = q.haze


def apply_render_quality(model: mujoco.MjModel, quality: str | RenderQuality) -> mujoco.MjModel:
    """Edit `model`'s visual settings in place for `quality` and return it.

    For any renderer built afterwards (mujoco.Renderer, dm_control): "fast" turns
    off shadow casting on every light, MSAA and material reflectance; "quality"
    turns on MSAA and a large shadow map (lights keep their own castshadow, so
    "fast" followed by "quality" does not bring shadows back).
    """
    q = get_quality(quality)
    model.vis.quality.offsamples = q.offsamples
    model.vis.quality.shadowsize = q.shadowsize_px
    model.vis.quality.numslices = q.numslices
    model.vis.quality.numstacks = q.numstacks
    if not q.shadows:
        model.light_castshadow[:] = 0
    if not q.reflections:
        model.mat_reflectance[:] = 0.0
    return model


def skip_sky_mipmaps(con: mujoco.MjrContext, model: mujoco.MjModel, px_per_90deg: float) -> bool:
    """Sample the skybox bilinearly instead of trilinearly when mipmaps cannot matter.

    llvmpipe pays for the second mip level on every sky pixel of every pass (a
    fisheye draws the sky five times: ~12 % of its frame). A skybox cube face holds
    `tex_width` texels over 90 degrees; when that is at most 1.5 texels per
    rendered pixel, bilinear sampling reads the same texels the first mip level
    would, and the image changes by at most one intensity level. Larger skies keep
    their mipmaps (no aliasing). Call with `con`'s GL context current; returns
    whether anything changed.
    """
    from OpenGL import GL  # noqa: PLC0415 - PyOpenGL binds to the back end (PYOPENGL_PLATFORM) at import

    changed = False
    for i in range(con.ntexture):
        if con.textureType[i] != mujoco.mjtTexture.mjTEXTURE_SKYBOX:
            continue
        if model.tex_width[i] > 1.5 * px_per_90deg:
            continue
        GL.glBindTexture(GL.GL_TEXTURE_CUBE_MAP, int(con.texture[i]))
        GL.glTexParameteri(GL.GL_TEXTURE_CUBE_MAP, GL.GL_TEXTURE_MIN_FILTER, GL.GL_LINEAR)
        GL.glBindTexture(GL.GL_TEXTURE_CUBE_MAP, 0)
        changed = True
    return changed


def read_offscreen_rgba(con: mujoco.MjrContext, out: np.ndarray) -> None:
    """Read the bottom-left (H, W) pixels of `con`'s offscreen buffer into `out`, (H, W, 4) uint8, bottom row first.

    RGBA is the buffer's own layout, which Mesa copies without converting: 16 against 57 us
    for mjr_readPixels' RGB on a 316 x 112 fisheye atlas (llvmpipe). Its alpha says which
    pixels a draw touched: mjr_render clears to alpha 0 and an opaque geom leaves 255
    (tests/test_fisheye_render.py checks both). The buffer must have no MSAA
    (con.offSamples == 0): a multisampled one needs resolving first, which mjr_readPixels does.
    Call with `con`'s GL context current.
    """
    from OpenGL import GL  # noqa: PLC0415 - PyOpenGL binds to the back end (PYOPENGL_PLATFORM) at import

    if con.offSamples:
        raise ValueError("read_offscreen_rgba reads a buffer without MSAA; use mujoco.mjr_readPixels")
    height, width = out.shape[:2]
    if out.shape != (height, width, 4) or out.dtype != np.uint8 or not out.flags.c_contiguous:
        raise ValueError(f"out must be a C-contiguous (H, W, 4) uint8 array, got {out.dtype} {out.shape}")
    GL.glBindFramebuffer(GL.GL_READ_FRAMEBUFFER, int(con.offFBO))
    GL.glReadBuffer(GL.GL_COLOR_ATTACHMENT0)
    GL.glReadPixels(0, 0, width, height, GL.GL_RGBA, GL.GL_UNSIGNED_BYTE, out.ctypes.data_as(ctypes.c_void_p))
