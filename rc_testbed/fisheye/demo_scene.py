"""A small self-contained scene with two camera mounts, for tests and benchmarks.

Two box "cars" on a checkered plane, each carrying a camera named
"car<i>/fisheye" that follows the project's mount convention: looking forward
along the car's +x with +y up (MJCF xyaxes="0 -1 0 0 0 1").
"""

from __future__ import annotations

import mujoco

MOUNTS = ("car0/fisheye", "car1/fisheye")

_XML = """
<mujoco model="fisheye_demo">
  <visual>
    <global offwidth="{offwidth}" offheight="{offheight}"/>
    <quality shadowsize="2048"/>
  </visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.2 0.3 0.4" rgb2="0.8 0.8 0.7"
             width="256" height="256" mark="edge" markrgb="1 1 1"/>
    <material name="grid" texture="grid" texrepeat="8 8" reflectance="0.2"/>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.5 0.7 0.9" rgb2="0.1 0.1 0.2"
             width="256" height="256"/>
  </asset>
  <worldbody>
    <light name="sun" pos="0 0 6" dir="0.2 0.1 -1" castshadow="true" diffuse="0.8 0.8 0.8"/>
    <!-- size[2] is the render grid spacing: a fine grid costs llvmpipe ~1 ms per face. -->
    <geom name="floor" type="plane" size="10 10 1" material="grid"/>
    <geom name="wall" type="box" pos="4 0 0.5" size="0.1 3 0.5" rgba="0.8 0.3 0.2 1"/>
    <geom name="pillar" type="cylinder" pos="1.5 1.5 0.4" size="0.15 0.4" rgba="0.3 0.8 0.3 1"/>
    <body name="car0" pos="0 0 0.1">
      <freejoint/>
      <geom type="box" size="0.25 0.12 0.07" rgba="0.9 0.6 0.1 1" mass="3"/>
      <camera name="car0/fisheye" pos="0.2 0 0.12" xyaxes="0 -1 0 0 0 1"/>
    </body>
    <body name="car1" pos="1.2 -0.5 0.1">
      <freejoint/>
      <geom type="box" size="0.25 0.12 0.07" rgba="0.2 0.4 0.9 1" mass="3"/>
      <camera name="car1/fisheye" pos="0.2 0 0.12" xyaxes="0 -1 0 0 0 1"/>
    </body>
  </worldbody>
</mujoco>
"""


def build_demo_scene(offwidth_px: int = 640, offheight_px: int = 480) -> mujoco.MjModel:
    """Compile the two-car demo scene (offscreen buffer size is settable to test growth)."""
    return mujoco.MjModel.from_xml_string(_XML.format(offwidth=offwidth_px, offheight=offheight_px))
