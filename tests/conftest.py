import os

# Tests render headless; choose EGL unless the caller picked a back end.
os.environ.setdefault("MUJOCO_GL", "egl")
