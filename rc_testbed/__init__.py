"""rc_testbed: a MuJoCo testbed of 1/8-scale RC cars (OP-CAS reproduction).

Importing the package selects EGL as MuJoCo's OpenGL back end unless the user
already chose one, because every renderer in this project is headless.
"""

import os as _os

# MuJoCo reads MUJOCO_GL when its rendering module is first imported, so this
# must run before anything imports mujoco.Renderer or dm_control's renderer.
_os.environ.setdefault("MUJOCO_GL", "egl")
if _os.environ["MUJOCO_GL"] == "egl":
    _os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

__version__ = "0.1.0"
