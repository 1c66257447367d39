<!-- The car alone on a plain floor, for inspecting the model (python -m mujoco.viewer --mjcf=assets/rc_car/scene.xml). -->
<mujoco model="rc_car scene">
  <include file="rc_car.xml"/>

  <visual>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.4 0.4 0.4"/>
  </visual>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.3 0.3 0.32" rgb2="0.4 0.4 0.42" width="256" height="256"/>
    <material name="grid" texture="grid" texrepeat="20 20" texuniform="false"/>
  </asset>

  <worldbody>
    <light name="sun" directional="true" pos="0 0 10" dir="0.3 0.2 -1"/>
    <geom name="floor" type="plane" size="20 20 0.05" material="grid" friction="1.0 0.005 0.0001"/>
  </worldbody>

  <keyframe>
    <key name="home" qpos="0 0 0.055 1 0 0 0  0 0 0 0 0 0"/>
  </keyframe>
</mujoco>
