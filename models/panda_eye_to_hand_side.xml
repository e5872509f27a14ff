<!--
  Eye-to-hand scene, camera beside the arm (panda_eye_to_hand_side): the fixed camera is at (0.61, 0.30, 0.325)
  in the world = robot base frame, 0.50 m from the flange home position (0.307, 0, 0.590), below and in front
  of it, looking at it. At home its line of sight is 58 deg off the marker plate's normal and comes from the
  flange's -y side, square to the side the eye-in-hand camera's housing stands on (camera_housing, on the
  flange's +x side, 21.5 mm proud of the discs), so the housing's image is clear of the discs. With the
  flange turned about its axis the camera looks across the housing instead, and the housing can come
  between the camera and the red or the yellow disc (scenario eye_to_hand_self_occlusion).

  Otherwise as panda_eye_to_hand: the Panda of panda.xml (whose flange carries a plate with 4 coloured discs,
  sites marker0..3: red, green, blue, yellow) watched by a fixed camera.

  Frames added: fixed_camera (body, vision convention: +Z optical axis, X right (horizontal), Y down);
  the MuJoCo <camera name="fixed_camera"> inside is turned by quat (0 1 0 0) = diag(1, -1, -1). Same
  intrinsics as the eye-in-hand camera (fovy = 2 atan(240/600)).

  Lighting: a directional lamp pointing up (along the plate's normal at home) that casts no shadows (the
  housing's shadow would darken a disc), the scene's light from above (the floor and the arm, for the
  external view; the discs face down, so it lights neither them nor, at home, their side walls), no headlight
  diffuse and a dim ambient. The discs are 2 mm thick cylinders: under a headlight their lit side walls,
  seen 58 deg off axis, pull every blob centroid 0.9 px off the projection of the disc's centre (the sites
  are on the top faces); lit this way the walls stay darker than the blob detector's value threshold and
  the centroids are within 0.2 px of the projections at home and at the scenario's start.

  The include path is relative to this file's directory (MuJoCo resolves every include relative
  to the top-level file), so this file is loaded directly, not included from elsewhere.
-->
<mujoco model="panda_eye_to_hand">
  <include file="panda.xml"/>

  <visual>
    <headlight ambient="0.15 0.15 0.15" diffuse="0 0 0"/>
  </visual>

  <worldbody>
    <light name="eye_to_hand_light" pos="0.4 0 1.5" dir="0 0 -1" directional="true"/>
    <light name="eye_to_hand_lamp" pos="0.3 0 0.05" dir="0 0 1" directional="true" castshadow="false"/>
    <geom name="floor" type="plane" size="1.5 1.5 0.05" rgba="0.8 0.8 0.8 1"/>
    <body name="fixed_camera" pos="0.61 0.30 0.325" quat="0.336603 -0.187011 -0.448212 0.806741">
      <geom name="fixed_camera_housing" type="box" size="0.02 0.02 0.03" pos="0 0 -0.031" rgba="0.1 0.1 0.1 1" contype="0" conaffinity="0"/>
      <camera name="fixed_camera" quat="0 1 0 0" fovy="43.60281897270362"/>
    </body>
  </worldbody>
</mujoco>
