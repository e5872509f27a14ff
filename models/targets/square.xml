<!-- Square target for line servoing: a black square of side 0.16 m on a white plate; its four edges
     are the four lines.

     Target frame `target` (mocap body). Visible face: the -z side (see four_points.xml). Corners (sites
     target_c0..c3, counter-clockwise seen from the camera side as for four_points):
       c0 = (-0.08, -0.08, 0), c1 = (0.08, -0.08, 0), c2 = (0.08, 0.08, 0), c3 = (-0.08, 0.08, 0).
     Line i joins corner i to corner i+1 (mod 4). -->
<mujoco model="square_target">
  <asset>
    <material name="ts_plate" rgba="0.92 0.92 0.92 1" specular="0" shininess="0"/>
    <material name="ts_square" rgba="0.05 0.05 0.05 1" specular="0"/>
  </asset>
  <worldbody>
    <body name="target" mocap="true" pos="0 0 1">
      <geom name="target_plate" type="box" size="0.15 0.15 0.004" pos="0 0 0.0045" material="ts_plate"
            contype="0" conaffinity="0"/>
      <geom name="target_square" type="box" size="0.08 0.08 0.0005" pos="0 0 0" material="ts_square"
            contype="0" conaffinity="0"/>
      <site name="target_c0" pos="-0.08 -0.08 0" size="0.002" group="5"/>
      <site name="target_c1" pos="0.08 -0.08 0" size="0.002" group="5"/>
      <site name="target_c2" pos="0.08 0.08 0" size="0.002" group="5"/>
      <site name="target_c3" pos="-0.08 0.08 0" size="0.002" group="5"/>
    </body>
  </worldbody>
</mujoco>
