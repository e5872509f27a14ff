<!-- A free-flying camera as a mocap body: the body frame `camera` is the vision camera frame
     (+Z forward, X right, Y down); the MuJoCo camera `camera` inside it looks along the body's +z with
     its Y axis up (xyaxes = (1,0,0), (0,-1,0), i.e. the rotation diag(1, -1, -1)). Intrinsics: 640x480,
     fovy = 2 atan(240/600) = 43.6028 deg, so px = py = 600 px. Included by the free_camera_* scenes. -->
<mujoco model="free_camera">
  <worldbody>
    <body name="camera" mocap="true" pos="0 0 0.5">
      <camera name="camera" xyaxes="1 0 0 0 -1 0" fovy="43.60281897270362" resolution="640 480"/>
    </body>
  </worldbody>
</mujoco>
