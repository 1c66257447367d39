"""A 185 degree fisheye camera for any MjModel, rendered headless from cube faces.

    from rc_testbed.fisheye import FisheyeLens, FisheyeRenderer
    with FisheyeRenderer(model, ["car0/fisheye"], FisheyeLens(size=160)) as cam:
        images = cam.render(data)  # uint8 (1, 160, 160, 3)

`FisheyeLens` is the pure lens model (project/unproject, intrinsics to publish);
`rc_testbed.fisheye.cube` the face layout and lookup tables; `FisheyeRenderer`
the thin GL shell around them.
"""

from rc_testbed.fisheye.lens import FisheyeLens
from rc_testbed.fisheye.renderer import FisheyeRenderer, camera_names

__all__ = ["FisheyeLens", "FisheyeRenderer", "camera_names"]
