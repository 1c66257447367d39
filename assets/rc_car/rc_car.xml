<!--
  1/8-scale four-wheel-drive RC car (OP-CAS paper's vehicle class).
  Every figure and its source is listed in README.md beside this file.

  Frames: the chassis origin sits on the rear-to-front mid-point of the axles, at
  axle height; +x forward, +y left, +z up. The drive train is four velocity
  actuators with a torque limit, which is a brushed DC motor model: torque =
  kv * (omega_cmd - omega), clipped to the stall torque (back-EMF braking when
  the command is below the wheel speed). Steering is two integrated-velocity
  position servos (act = angle set-point); the Python command mapping
  (rc_testbed/world/commands.py) sets the inner and outer wheel angles by the
  Ackermann relation, and the vehicle interface (rc_testbed/world/interface.py)
  slews the set-points at the servo's rated speed.
-->
<mujoco model="rc_car">
  <compiler angle="radian" autolimits="true"/>

  <option timestep="0.002" integrator="implicitfast" cone="elliptic"/>

  <default>
    <default class="rc_car">
      <joint damping="0" armature="0"/>
      <default class="visual">
        <geom contype="0" conaffinity="0" group="2" density="0"/>
      </default>
      <default class="collision">
        <geom group="3" contype="1" conaffinity="1" condim="3" friction="0.6 0.005 0.0001"/>
      </default>
      <default class="tire">
        <!-- Ellipsoids give a single smooth contact on a flat floor; friction 1.0 as a foam/rubber RC tyre on a hall floor. -->
        <geom type="ellipsoid" size="0.055 0.0225 0.055" group="3" contype="1" conaffinity="1" condim="3"
              friction="1.0 0.005 0.0001" mass="0.15" solref="0.004 1" solimp="0.95 0.99 0.001"/>
      </default>
      <default class="spin">
        <!-- Rolling resistance of the drive train. -->
        <joint type="hinge" axis="0 1 0" damping="0.0001" armature="0.0005"/>
      </default>
      <default class="steer">
        <joint type="hinge" axis="0 0 1" range="-0.45 0.45" damping="0.01" armature="0.005"/>
        <!-- An integrated-velocity servo: act is the angle set-point, ctrl its rate, so the
             vehicle interface (rc_testbed/world/interface.py) slews it without per-step Python. -->
        <intvelocity kp="20" dampratio="1" actrange="-0.45 0.45" ctrlrange="-100 100"/>
      </default>
      <default class="drive">
        <!-- kv = stall torque / no-load wheel speed; forcerange = stall torque per wheel. -->
        <velocity kv="0.005" forcerange="-0.32 0.32" ctrlrange="-128 128"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="body_paint" rgba="0.8 0.1 0.1 1" specular="0.5" shininess="0.5"/>
    <material name="chassis_black" rgba="0.08 0.08 0.08 1"/>
    <material name="tire_rubber" rgba="0.05 0.05 0.05 1"/>
    <material name="rim_silver" rgba="0.7 0.7 0.72 1"/>
  </asset>

  <worldbody>
    <body name="chassis" pos="0 0 0.055" childclass="rc_car">
      <freejoint name="root"/>
      <geom name="chassis_collision" class="collision" type="box" size="0.24 0.1 0.035" pos="0 0 0.025" mass="3.2"/>
      <geom name="chassis_plate" class="visual" type="box" size="0.2 0.09 0.01" pos="0 0 -0.005" material="chassis_black"/>
      <geom name="body_shell" class="visual" type="box" size="0.2 0.115 0.035" pos="-0.01 0 0.045" material="body_paint"/>
      <geom name="cabin" class="visual" type="box" size="0.09 0.08 0.025" pos="-0.03 0 0.1" material="body_paint"/>
      <geom name="rear_wing" class="visual" type="box" size="0.03 0.12 0.004" pos="-0.22 0 0.13" material="chassis_black"/>
      <geom name="camera_housing" class="visual" type="box" size="0.02 0.02 0.015" pos="0.07 0 0.135" material="chassis_black"/>

      <!-- The paper's 185 degree camera: forward-looking, on the roof. MuJoCo cameras look along -z with +y up. -->
      <camera name="fisheye" pos="0.09 0 0.14" xyaxes="0 -1 0 0 0 1" fovy="90"/>
      <camera name="chase" pos="-1.4 0 0.75" xyaxes="0 -1 0 0.45 0 0.893" fovy="60"/>

      <site name="imu" pos="0 0 0.03" size="0.01" group="4"/>
      <!-- Rangefinder mounts for the distance-sensor task: each site's +z is the ray. -->
      <site name="range_left" pos="0.24 0.08 0.03" zaxis="0.7071 0.7071 0" size="0.01" group="4"/>
      <site name="range_center" pos="0.25 0 0.03" zaxis="1 0 0" size="0.01" group="4"/>
      <site name="range_right" pos="0.24 -0.08 0.03" zaxis="0.7071 -0.7071 0" size="0.01" group="4"/>

      <body name="front_left_knuckle" pos="0.165 0.13 0">
        <joint name="front_left_steer" class="steer"/>
        <geom name="front_left_knuckle_geom" class="visual" type="sphere" size="0.012" mass="0.05" density="1000"/>
        <body name="front_left_wheel">
          <joint name="front_left_spin" class="spin"/>
          <geom name="front_left_tire" class="tire"/>
          <geom name="front_left_rim" class="visual" type="cylinder" size="0.035 0.024" euler="1.5708 0 0" material="rim_silver"/>
        </body>
      </body>
      <body name="front_right_knuckle" pos="0.165 -0.13 0">
        <joint name="front_right_steer" class="steer"/>
        <geom name="front_right_knuckle_geom" class="visual" type="sphere" size="0.012" mass="0.05" density="1000"/>
        <body name="front_right_wheel">
          <joint name="front_right_spin" class="spin"/>
          <geom name="front_right_tire" class="tire"/>
          <geom name="front_right_rim" class="visual" type="cylinder" size="0.035 0.024" euler="1.5708 0 0" material="rim_silver"/>
        </body>
      </body>
      <body name="rear_left_wheel" pos="-0.165 0.13 0">
        <joint name="rear_left_spin" class="spin"/>
        <geom name="rear_left_tire" class="tire"/>
        <geom name="rear_left_rim" class="visual" type="cylinder" size="0.035 0.024" euler="1.5708 0 0" material="rim_silver"/>
      </body>
      <body name="rear_right_wheel" pos="-0.165 -0.13 0">
        <joint name="rear_right_spin" class="spin"/>
        <geom name="rear_right_tire" class="tire"/>
        <geom name="rear_right_rim" class="visual" type="cylinder" size="0.035 0.024" euler="1.5708 0 0" material="rim_silver"/>
      </body>
    </body>
  </worldbody>

  <contact>
    <!-- Wheels sit in the body's wheel arches; only the floor and other cars touch them. -->
    <exclude body1="chassis" body2="front_left_wheel"/>
    <exclude body1="chassis" body2="front_right_wheel"/>
    <exclude body1="chassis" body2="rear_left_wheel"/>
    <exclude body1="chassis" body2="rear_right_wheel"/>
  </contact>

  <actuator>
    <intvelocity name="steer_left" joint="front_left_steer" class="steer"/>
    <intvelocity name="steer_right" joint="front_right_steer" class="steer"/>
    <velocity name="drive_front_left" joint="front_left_spin" class="drive"/>
    <velocity name="drive_front_right" joint="front_right_spin" class="drive"/>
    <velocity name="drive_rear_left" joint="rear_left_spin" class="drive"/>
    <velocity name="drive_rear_right" joint="rear_right_spin" class="drive"/>
  </actuator>

  <sensor>
    <velocimeter name="body_velocity" site="imu"/>
  </sensor>
</mujoco>
