<!-- Disc target for ellipse / image-moment servoing: a black disc of radius 0.06 m on a white plate.

     Target frame `target` (mocap body). Visible face: the -z side (see four_points.xml). The disc is the
     circle of centre (0, 0, 0) and radius 0.06 m in the plane z = 0 (site target_center; sites
     target_r0..r3 on its rim at angles 0, 90, 180, 270 deg). -->
<mujoco model="disc_target">
  <asset>
    <material name="td_plate" rgba="0.92 0.92 0.92 1" specular="0" shininess="0"/>
    <material name="td_disc" rgba="0.05 0.05 0.05 1" specular="0"/>
  </asset>
  <worldbody>
    <body name="target" mocap="true" pos="0 0 1">
      <geom name="target_plate" type="box" size="0.15 0.15 0.004" pos="0 0 0.0045" material="td_plate"
            contype="0" conaffinity="0"/>
      <geom name="target_disc" type="cylinder" size="0.06 0.0005" pos="0 0 0" material="td_disc"
            contype="0" conaffinity="0"/>
      <site name="target_center" pos="0 0 0" size="0.002" group="5"/>
      <site name="target_r0" pos="0.06 0 0" size="0.002" group="5"/>
      <site name="target_r1" pos="0 0.06 0" size="0.002" group="5"/>
      <site name="target_r2" pos="-0.06 0 0" size="0.002" group="5"/>
      <site name="target_r3" pos="0 -0.06 0" size="0.002" group="5"/>
    </body>
  </worldbody>
</mujoco>
