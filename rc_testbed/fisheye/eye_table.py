"""A float32 view of an MjvScene's two GL cameras (eyes), so that a face's camera is one write.

The fisheye points both eyes along each of its faces, five faces a mount: through the
bindings that is seven attribute writes an eye, some 70 a frame for one mount, each
dearer than the numpy write of a whole face's camera. mjvGLCamera is a plain C struct
(mjvisualize.h): pos[3], forward[3], up[3], then frustum center, width, bottom, top,
near and far as floats, then the orthographic flag as an int. The layout is checked
against the bindings when the view is made (addresses and round trips through the
second eye, restored after); if MuJoCo ever changes the struct, `eye_table` returns
None and the renderer writes through the bindings.
"""

from __future__ import annotations

import ctypes

import mujoco
import numpy as np

from rc_testbed.fisheye.geom_table import buffer_address

# Words (4 bytes) into one mjvGLCamera.
POSE = slice(0, 9)  # pos, forward, up
FRUSTUM = slice(9, 13)  # center, width, bottom, top
POSE_AND_FRUSTUM = slice(0, 13)
NEAR, FAR, ORTHOGRAPHIC = 13, 14, 15
_SCALARS = ("frustum_center", "frustum_width", "frustum_bottom", "frustum_top", "frustum_near", "frustum_far")


def eye_table(scene: mujoco.MjvScene) -> tuple[np.ndarray, np.ndarray] | None:
    """(float32 (2, words), int32 (2, words)) views aliasing `scene`'s two GL cameras, or None.

    Write a face's camera into words POSE_AND_FRUSTUM, near and far into NEAR and FAR
    (floats) and the orthographic flag into ORTHOGRAPHIC (an int, through the second view).
    The views are valid while `scene` lives.
    """
    eyes = scene.camera
    base = buffer_address(eyes[0].pos)
    stride = buffer_address(eyes[1].pos) - base
    if stride % 4 or stride < 4 * (ORTHOGRAPHIC + 1):
        return None
    if (buffer_address(eyes[0].forward) - base, buffer_address(eyes[0].up) - base) != (12, 24):
        return None
    words = (ctypes.c_byte * (2 * stride)).from_address(base)
    floats = np.frombuffer(memoryview(words), dtype=np.float32).reshape(2, stride // 4)
    ints = floats.view(np.int32)
    probe = eyes[1]
    saved_words = floats[1].copy()
    try:
        sentinels = np.arange(1.25, 1.25 + 0.5 * len(_SCALARS), 0.5, dtype=np.float32)
        floats[1, FRUSTUM.start : FAR + 1] = sentinels
        ints[1, ORTHOGRAPHIC] = 1
        ok = tuple(getattr(probe, name) for name in _SCALARS) == tuple(float(s) for s in sentinels)
        ok = ok and probe.orthographic == 1
        probe.frustum_near = 7.75
        ok = ok and floats[1, NEAR] == np.float32(7.75)
    finally:
        floats[1] = saved_words
    return (floats, ints) if ok else None
