<!-- ArUco marker plate for PBVS: marker DICT_4X4_50 id 0 (aruco_4x4_50_id0.png, generated with
     cv2.aruco.generateImageMarker: 240 px marker inside a 320 px image with a 40 px white border),
     printed on a 0.16 m square plate, so the black marker square has side 0.12 m.

     Target frame `target` (mocap body) at the marker centre. Visible face: the -z side (see
     four_points.xml). Marker corners in OpenCV's order (top-left, top-right, bottom-right, bottom-left
     of the marker image), sites target_m0..m3:
       m0 = (-0.06, -0.06, 0), m1 = (0.06, -0.06, 0), m2 = (0.06, 0.06, 0), m3 = (-0.06, 0.06, 0).
     The plate is a textured mesh quad with explicit texture coordinates, so the image maps exactly. -->
<mujoco model="aruco_target">
  <asset>
    <texture name="ta_marker" type="2d" file="aruco_4x4_50_id0.png"/>
    <material name="ta_marker" texture="ta_marker" specular="0" shininess="0" emission="0.3"/>
    <material name="ta_back" rgba="0.3 0.3 0.3 1"/>
    <mesh name="ta_quad" inertia="shell"
          vertex="-0.08 -0.08 0  0.08 -0.08 0  0.08 0.08 0  -0.08 0.08 0"
          texcoord="0 0  1 0  1 1  0 1"
          face="0 2 1  0 3 2"/>
  </asset>
  <worldbody>
    <body name="target" mocap="true" pos="0 0 1">
      <geom name="target_marker" type="mesh" mesh="ta_quad" material="ta_marker" contype="0" conaffinity="0"/>
      <geom name="target_back" type="box" size="0.085 0.085 0.003" pos="0 0 0.0035" material="ta_back"
            contype="0" conaffinity="0"/>
      <site name="target_m0" pos="-0.06 -0.06 0" size="0.002" group="5"/>
      <site name="target_m1" pos="0.06 -0.06 0" size="0.002" group="5"/>
      <site name="target_m2" pos="0.06 0.06 0" size="0.002" group="5"/>
      <site name="target_m3" pos="-0.06 0.06 0" size="0.002" group="5"/>
    </body>
  </worldbody>
</mujoco>
