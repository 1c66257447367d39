"""One framebuffer per cube face, so that mjr_render's clear covers a whole buffer.

mjr_render clears its viewport with the scissor test on. Where the viewport is part
of a larger buffer (the atlas that holds every face), Mesa cannot clear tile by tile
and draws a quad through its whole pipeline instead: on llvmpipe about 42 us for one
102 x 56 face, some 7 ns a pixel. A buffer the size of its face lets the scissor
cover all of it, and the clear becomes a flag on each tile.

Each face is read straight into its place in the host's atlas (GL_PACK_ROW_LENGTH),
so the tables that resample the atlas into fisheye images stay as they are. A face
drawn at another place in a buffer is rounded a hair differently by llvmpipe, so a few
pixels move by an intensity level against the same face drawn inside the atlas.

mjr_render draws into whichever framebuffer is bound when it is called and binds its
context's own as it returns. Its shadow pass binds the context's buffer in the middle
of a render, and a multisampled buffer needs resolving, so faces drawn with shadows or
MSAA stay in the atlas: FisheyeRenderer chooses per frame.

GL calls go through PyOpenGL's raw entry points: the wrapped ones check glGetError
after every call, which costs more than the call on the per-frame path. The buffers are
checked once, when they are made.
"""

from __future__ import annotations

import ctypes
from collections.abc import Sequence
from typing import Any

import mujoco
import numpy as np

from rc_testbed.fisheye.cube import Viewport


def _depth_format(GL: Any) -> int:  # noqa: N803 - the module, named as PyOpenGL names it
    """The depth-stencil format MuJoCo gives its own offscreen buffer: 32-bit float depth where
    the GL has it (core since OpenGL 3.0), which keeps MuJoCo's reversed depth range as precise
    in a face's buffer as in the atlas; else 24-bit."""
    version = GL.glGetString(GL.GL_VERSION) or b""
    major = int(version.split(b".")[0]) if version[:1].isdigit() else 0
    depth_format: int = GL.GL_DEPTH32F_STENCIL8 if major >= 3 else GL.GL_DEPTH24_STENCIL8
    return depth_format


class FaceBuffers:
    """Colour (RGBA8) and depth-stencil framebuffers, one per viewport, in the current GL context.

    `bind(v)` makes viewport v's buffer the target of the next mjr_render (draw it with
    `rects[v]`); `read_into(atlas_rgba)` copies every face into its place in the atlas.
    Free with `free()` while the context is current.
    """

    def __init__(self, viewports: Sequence[Viewport], atlas_width_px: int, atlas_height_px: int) -> None:
        # PyOpenGL binds to the back end (PYOPENGL_PLATFORM), which rc_testbed.gl chose when it made the context.
        from OpenGL import GL  # noqa: PLC0415
        from OpenGL.raw.GL.VERSION import GL_1_0, GL_3_0  # type: ignore[attr-defined]  # noqa: PLC0415 - not in its stubs

        self._GL = GL
        self._bind_framebuffer = GL_3_0.glBindFramebuffer
        self._pixel_store = GL_1_0.glPixelStorei
        self._read_pixels = GL_1_0.glReadPixels
        self._atlas_shape = (atlas_height_px, atlas_width_px, 4)
        self._sizes = [(vp.face.width_px, vp.face.height_px) for vp in viewports]
        # Byte offset of each face's bottom-left pixel in a C-ordered (H, W, 4) atlas.
        self._offsets = [4 * (vp.y * atlas_width_px + vp.x) for vp in viewports]
        self.rects = [mujoco.MjrRect(0, 0, w, h) for w, h in self._sizes]
        self._depth_format = _depth_format(GL)
        self._framebuffers: list[int] = []
        self._renderbuffers: list[int] = []
        try:
            for width, height in self._sizes:
                self._framebuffers.append(self._make_framebuffer(width, height))
        except Exception:
            self.free()
            raise

    def _make_framebuffer(self, width: int, height: int) -> int:
        GL = self._GL
        framebuffer = int(GL.glGenFramebuffers(1))
        GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, framebuffer)
        for storage, attachment in (
            (GL.GL_RGBA8, GL.GL_COLOR_ATTACHMENT0),
            (self._depth_format, GL.GL_DEPTH_STENCIL_ATTACHMENT),  # mjr_render clears and may use stencil
        ):
            renderbuffer = int(GL.glGenRenderbuffers(1))
            self._renderbuffers.append(renderbuffer)
            GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, renderbuffer)
            GL.glRenderbufferStorage(GL.GL_RENDERBUFFER, storage, width, height)
            GL.glFramebufferRenderbuffer(GL.GL_FRAMEBUFFER, attachment, GL.GL_RENDERBUFFER, renderbuffer)
        GL.glReadBuffer(GL.GL_COLOR_ATTACHMENT0)  # a framebuffer's own state: set once
        status = GL.glCheckFramebufferStatus(GL.GL_FRAMEBUFFER)
        GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, 0)
        GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, 0)
        if status != GL.GL_FRAMEBUFFER_COMPLETE:
            raise RuntimeError(f"a {width}x{height} face framebuffer is incomplete (status 0x{int(status):x})")
        return framebuffer

    def bind(self, face: int) -> None:
        """Make face `face`'s buffer the one mjr_render draws into next."""
        self._bind_framebuffer(self._GL.GL_FRAMEBUFFER, self._framebuffers[face])

    def read_into(self, atlas_rgba: np.ndarray) -> None:
        """Copy every face into its viewport of `atlas_rgba` (H, W, 4) uint8, bottom row first.

        Pixels between faces are left as they are.
        """
        if atlas_rgba.shape != self._atlas_shape or atlas_rgba.dtype != np.uint8 or not atlas_rgba.flags.c_contiguous:
            raise ValueError(f"atlas must be a C-contiguous {self._atlas_shape} uint8 array")
        GL = self._GL
        base = atlas_rgba.ctypes.data
        self._pixel_store(GL.GL_PACK_ROW_LENGTH, self._atlas_shape[1])
        try:
            for framebuffer, (width, height), offset in zip(self._framebuffers, self._sizes, self._offsets):
                self._bind_framebuffer(GL.GL_READ_FRAMEBUFFER, framebuffer)
                self._read_pixels(0, 0, width, height, GL.GL_RGBA, GL.GL_UNSIGNED_BYTE, ctypes.c_void_p(base + offset))
        finally:
            self._pixel_store(GL.GL_PACK_ROW_LENGTH, 0)

    def free(self) -> None:
        """Delete the buffers (the context that made them must be current). Safe to call twice."""
        GL = self._GL
        if self._framebuffers:
            GL.glDeleteFramebuffers(len(self._framebuffers), self._framebuffers)
            self._framebuffers = []
        if self._renderbuffers:
            GL.glDeleteRenderbuffers(len(self._renderbuffers), self._renderbuffers)
            self._renderbuffers = []
