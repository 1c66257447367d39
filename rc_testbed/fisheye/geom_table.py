"""A numpy view of an MjvScene's geom buffer, for per-frame work without a Python loop.

The bindings hand out one wrapper object per mjvGeom; reading three fields of
every geom that way costs ~1.5 us per geom per frame, more than the culling it
feeds saves on a small scene. mjvGeom is a plain C struct (mjvisualize.h), so a
structured dtype over the buffer reads and writes the fields that culling needs
for all geoms at once. The layout is checked against the bindings when the view
is made (field addresses and round-trips through a spare slot); if MuJoCo ever
changes the struct, `geom_table` returns None and the renderer draws without culling.
"""

from __future__ import annotations

import ctypes

import mujoco
import numpy as np

# Offsets from mujoco/include/mujoco/mjvisualize.h (MuJoCo 3.x-4.x): ten ints,
# size[3], pos[3], mat[9], rgba[4], four floats, texrepeat[2], castshadow, label[100],
# then camdist, modelrbound, transparent; 256 bytes with padding.
_FIELDS = {
    "type": (np.int32, 0),
    "objtype": (np.int32, 8),
    "objid": (np.int32, 12),
    "size": ((np.float32, 3), 40),
    "pos": ((np.float32, 3), 52),
    "mat": ((np.float32, 9), 64),
    "rgba": ((np.float32, 4), 100),
    "modelrbound": (np.float32, 248),
}
_ITEMSIZE = 256
GEOM_ITEMSIZE = _ITEMSIZE
GEOM_FIELD_OFFSETS = {name: offset for name, (_, offset) in _FIELDS.items()}  # bytes into a geom
GEOM_DTYPE = np.dtype(
    {
        "names": list(_FIELDS),
        "formats": [f[0] for f in _FIELDS.values()],
        "offsets": [f[1] for f in _FIELDS.values()],
        "itemsize": _ITEMSIZE,
    }
)


def buffer_address(array: np.ndarray) -> int:
    """Where `array`'s data starts: the bindings' arrays alias MuJoCo's own structs."""
    address: int = array.__array_interface__["data"][0]
    return address


def geom_table(scene: mujoco.MjvScene) -> np.ndarray | None:
    """Structured array (scene.maxgeom,) aliasing scene's geoms, or None if the layout differs.

    Writes go straight to the scene (that is the point); the view is valid while
    `scene` lives. Check `scene.ngeom` for how many entries are current.
    """
    geoms = scene.geoms
    if scene.maxgeom < 2:
        return None
    base = buffer_address(geoms[0].size) - _FIELDS["size"][1]
    if buffer_address(geoms[1].size) - buffer_address(geoms[0].size) != _ITEMSIZE:
        return None
    for name in ("pos", "mat", "rgba"):
        if buffer_address(getattr(geoms[0], name)) - base != _FIELDS[name][1]:
            return None
    buffer = (ctypes.c_byte * (_ITEMSIZE * scene.maxgeom)).from_address(base)
    table = np.frombuffer(buffer, dtype=GEOM_DTYPE)
    # Round-trip the scalar fields through the last slot, which updateScene only
    # fills when the buffer is full, and restore it.
    probe, row = geoms[scene.maxgeom - 1], table[scene.maxgeom - 1]
    names = ("type", "objtype", "objid", "modelrbound")
    sentinel = (7, 5, 123457, 0.625)
    saved = tuple(getattr(probe, name) for name in names)
    try:
        for name, value in zip(names, sentinel):
            setattr(probe, name, value)
        ok = tuple(row[name].item() for name in names) == sentinel
    finally:
        for name, value in zip(names, saved):
            setattr(probe, name, value)
    return table if ok else None
