<!--
  Pan-tilt unit, 2 dof: pan about the world z axis, tilt about the pan link's y axis.
  At q = 0 the camera looks along world +x (image X right = world -y, image Y down = world -z).

  Frames: pan_tilt_base (= world), pan_link, tilt_link, flange (the tilt head, = end-effector),
  end_effector (site), camera (vision convention) at eMc = [R, (0.03, 0, 0.04)] with
  R = [[0, 0, 1], [-1, 0, 0], [0, -1, 0]] (camera z = flange x).
  The MuJoCo <camera name="camera"> is turned by quat (0 1 0 0) = diag(1, -1, -1).
  Actuators: <velocity> actuators, ctrlrange = velocity limits 2 [rad/s]; gravcomp="1".
-->
<mujoco model="pan_tilt">
  <compiler angle="radian" autolimits="true"/>
  <option integrator="implicitfast" timestep="0.002"/>

  <default>
    <default class="pan_tilt">
      <joint type="hinge" armature="0.01"/>
      <geom contype="0" conaffinity="0" group="1" rgba="0.3 0.3 0.32 1"/>
      <site group="4" size="0.005"/>
    </default>
  </default>

  <worldbody>
    <body name="pan_tilt_base" childclass="pan_tilt">
      <inertial pos="0 0 0.04" mass="0.5" diaginertia="0.0005 0.0005 0.0005"/>
      <geom type="cylinder" size="0.05 0.04" pos="0 0 0.04"/>
      <body name="pan_link" pos="0 0 0.1" gravcomp="1">
        <inertial pos="0 0 0.02" mass="0.3" diaginertia="0.0003 0.0003 0.0003"/>
        <joint name="pan" axis="0 0 1" range="-2.9 2.9"/>
        <geom type="box" size="0.04 0.05 0.01" pos="0 0 -0.01"/>
        <geom type="box" size="0.01 0.005 0.03" pos="0 0.045 0.02"/>
        <geom type="box" size="0.01 0.005 0.03" pos="0 -0.045 0.02"/>
        <body name="tilt_link" pos="0 0 0.04" gravcomp="1">
          <inertial pos="0.01 0 0" mass="0.2" diaginertia="0.0002 0.0002 0.0002"/>
          <joint name="tilt" axis="0 1 0" range="-1.4 1.4"/>
          <geom type="cylinder" size="0.01 0.04" quat="0.7071067811865476 0.7071067811865476 0 0"/>
          <body name="flange" gravcomp="1">
            <site name="end_effector"/>
            <!-- camera, vision convention: optical axis = flange x -->
            <body name="camera" pos="0.03 0 0.04" quat="0.5 -0.5 0.5 -0.5" gravcomp="1">
              <inertial pos="0 0 -0.02" mass="0.1" diaginertia="2e-5 2e-5 2e-5"/>
              <geom name="pan_tilt_camera_housing" type="box" size="0.025 0.02 0.03" pos="0 0 -0.031" rgba="0.1 0.1 0.1 1"/>
              <camera name="camera" quat="0 1 0 0" fovy="43.60281897270362"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <velocity name="pan" joint="pan" kv="2" ctrlrange="-2 2" forcerange="-5 5"/>
    <velocity name="tilt" joint="tilt" kv="2" ctrlrange="-2 2" forcerange="-5 5"/>
  </actuator>

  <keyframe>
    <key name="home" qpos="0 0.3"/>
  </keyframe>
</mujoco>
