<!--
  Differential-drive mobile base with two cameras: `camera` on a pan head, `base_camera` fixed on the
  chassis. Two driven wheels with real contacts (hinge joints, <velocity> actuators) and two
  frictionless ball casters (condim 1).

  Frames: `base` (free joint; origin at the middle of the wheel axle, x forward, y left, z up; the
  unicycle's reference point: its velocity is v along x, its angular velocity omega about z),
  `left_wheel` / `right_wheel` (hinges about base y, at y = +-0.13 m: track b = 0.26 m, radius
  r = 0.05 m: the `left_wheel_tyre` / `right_wheel_tyre` cylinders), `pan_link` (hinge `pan` about
  base z, 0.1 m ahead of the axle, 0.25 m above it), `camera` (vision convention, on the pan head,
  0.35 m above the floor, pitched 35 deg down) and `base_camera` (vision convention, fixed on the
  chassis front, 0.25 m above the floor, pitched 40 deg down).
  Vision body rotation, pitched alpha down: columns x_c = -y_base, y_c = (-sin a, 0, -cos a),
  z_c = (cos a, 0, -sin a); the MuJoCo <camera> inside is turned by quat (0 1 0 0) = diag(1, -1, -1).
  Actuators: `left_wheel`, `right_wheel` <velocity>, ctrlrange +-10 rad/s (0.5 m/s at the rim);
  `pan` <velocity>, ctrlrange +-1.5 rad/s, range +-1.5 rad.
-->
<mujoco model="mobile_base">
  <compiler angle="radian" autolimits="true"/>
  <option integrator="implicitfast" timestep="0.002"/>

  <default>
    <default class="mobile">
      <geom contype="0" conaffinity="0" group="1" rgba="0.85 0.55 0.15 1"/>
      <site group="4" size="0.005"/>
    </default>
  </default>

  <worldbody>
    <body name="base" pos="0 0 0.05" childclass="mobile">
      <freejoint name="base_free"/>
      <inertial pos="0 0 0.05" mass="4" diaginertia="0.04 0.05 0.07"/>
      <geom name="chassis" type="box" size="0.16 0.1 0.04" pos="0 0 0.05"/>
      <geom name="mast" type="cylinder" size="0.012 0.08" pos="0.1 0 0.17" rgba="0.3 0.3 0.32 1"/>
      <!-- ball casters, front and back: frictionless contacts (condim 1) -->
      <geom name="front_caster" type="sphere" size="0.02" pos="0.13 0 -0.029" contype="1" conaffinity="1"
            condim="1" rgba="0.2 0.2 0.2 1"/>
      <geom name="back_caster" type="sphere" size="0.02" pos="-0.13 0 -0.029" contype="1" conaffinity="1"
            condim="1" rgba="0.2 0.2 0.2 1"/>
      <body name="left_wheel" pos="0 0.13 0">
        <inertial pos="0 0 0" mass="0.3" diaginertia="0.0002 0.0004 0.0002"/>
        <joint name="left_wheel" type="hinge" axis="0 1 0" damping="0.001"/>
        <geom name="left_wheel_tyre" type="cylinder" size="0.05 0.01" quat="0.7071067811865476 0.7071067811865476 0 0"
              contype="1" conaffinity="1" friction="1.2 0.01 0.001" rgba="0.1 0.1 0.1 1"/>
      </body>
      <body name="right_wheel" pos="0 -0.13 0">
        <inertial pos="0 0 0" mass="0.3" diaginertia="0.0002 0.0004 0.0002"/>
        <joint name="right_wheel" type="hinge" axis="0 1 0" damping="0.001"/>
        <geom name="right_wheel_tyre" type="cylinder" size="0.05 0.01" quat="0.7071067811865476 0.7071067811865476 0 0"
              contype="1" conaffinity="1" friction="1.2 0.01 0.001" rgba="0.1 0.1 0.1 1"/>
      </body>
      <body name="pan_link" pos="0.1 0 0.25">
        <inertial pos="0 0 0.02" mass="0.2" diaginertia="0.0002 0.0002 0.0002"/>
        <joint name="pan" type="hinge" axis="0 0 1" range="-1.5 1.5" armature="0.01"/>
        <geom type="box" size="0.03 0.04 0.01" pos="0 0 0.01" rgba="0.3 0.3 0.32 1"/>
        <body name="camera" pos="0.02 0 0.05" quat="0.3265055756219769 -0.62721137512625 0.6272113751262499 -0.3265055756219769">
          <inertial pos="0 0 -0.02" mass="0.05" diaginertia="1e-5 1e-5 1e-5"/>
          <geom name="camera_housing" type="box" size="0.025 0.02 0.02" pos="0 0 -0.021" rgba="0.1 0.1 0.1 1"/>
          <camera name="camera" quat="0 1 0 0" fovy="43.60281897270362"/>
        </body>
      </body>
      <body name="base_camera" pos="0.165 0 0.2" quat="0.29883623873011983 -0.6408563820557885 0.6408563820557885 -0.29883623873011983">
        <inertial pos="0 0 -0.01" mass="0.05" diaginertia="1e-5 1e-5 1e-5"/>
        <geom name="base_camera_housing" type="box" size="0.02 0.015 0.01" pos="0 0 -0.011" rgba="0.1 0.1 0.1 1"/>
        <camera name="base_camera" quat="0 1 0 0" fovy="43.60281897270362"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <velocity name="left_wheel" joint="left_wheel" kv="2" ctrlrange="-10 10" forcerange="-4 4"/>
    <velocity name="right_wheel" joint="right_wheel" kv="2" ctrlrange="-10 10" forcerange="-4 4"/>
    <velocity name="pan" joint="pan" kv="1" ctrlrange="-1.5 1.5" forcerange="-2 2"/>
  </actuator>
</mujoco>
