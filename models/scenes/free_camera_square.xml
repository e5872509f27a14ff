<!-- Free-flying camera (mocap) and the square target: for measurement tests without a robot. -->
<mujoco model="free_camera_square">
  <include file="common.xml"/>
  <include file="free_camera.xml"/>
  <include file="../targets/square.xml"/>
</mujoco>
