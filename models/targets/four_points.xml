<!-- Planar 4-point target: a white plate carrying four coloured discs (red, green, blue, yellow).

     Target frame `target` (a mocap body: the harness sets its pose). The visible face is the plate's
     -z side, so a camera with cMo = (R = I, t = (0, 0, Z)) looks at it face on, as in ViSP's
     tutorial-ibvs-4pts. Object points oP [m] (sites target_p0..p3, in this order):
       p0 = (-0.1, -0.1, 0) red, p1 = (0.1, -0.1, 0) green, p2 = (0.1, 0.1, 0) blue, p3 = (-0.1, 0.1, 0) yellow.
     Disc radius 0.015 m. Include from a scene: <include file="../targets/four_points.xml"/>. -->
<mujoco model="four_points_target">
  <asset>
    <material name="tp_plate" rgba="0.92 0.92 0.92 1" specular="0" shininess="0"/>
    <material name="tp_red" rgba="1 0 0 1" emission="0.6" specular="0"/>
    <material name="tp_green" rgba="0 1 0 1" emission="0.6" specular="0"/>
    <material name="tp_blue" rgba="0 0 1 1" emission="0.6" specular="0"/>
    <material name="tp_yellow" rgba="1 1 0 1" emission="0.6" specular="0"/>
  </asset>
  <worldbody>
    <body name="target" mocap="true" pos="0 0 1">
      <geom name="target_plate" type="box" size="0.15 0.15 0.004" pos="0 0 0.0045" material="tp_plate"
            contype="0" conaffinity="0"/>
      <geom name="target_disc0" type="cylinder" size="0.015 0.0005" pos="-0.1 -0.1 0" material="tp_red"
            contype="0" conaffinity="0"/>
      <geom name="target_disc1" type="cylinder" size="0.015 0.0005" pos="0.1 -0.1 0" material="tp_green"
            contype="0" conaffinity="0"/>
      <geom name="target_disc2" type="cylinder" size="0.015 0.0005" pos="0.1 0.1 0" material="tp_blue"
            contype="0" conaffinity="0"/>
      <geom name="target_disc3" type="cylinder" size="0.015 0.0005" pos="-0.1 0.1 0" material="tp_yellow"
            contype="0" conaffinity="0"/>
      <site name="target_p0" pos="-0.1 -0.1 0" size="0.002" group="5"/>
      <site name="target_p1" pos="0.1 -0.1 0" size="0.002" group="5"/>
      <site name="target_p2" pos="0.1 0.1 0" size="0.002" group="5"/>
      <site name="target_p3" pos="-0.1 0.1 0" size="0.002" group="5"/>
    </body>
  </worldbody>
</mujoco>
