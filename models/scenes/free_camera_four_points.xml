<!-- Free-flying camera (mocap) and the four_points target: for measurement tests without a robot. -->
<mujoco model="free_camera_four_points">
  <include file="common.xml"/>
  <include file="free_camera.xml"/>
  <include file="../targets/four_points.xml"/>
</mujoco>
