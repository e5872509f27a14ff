<!-- Free-flying camera (mocap) and the disc target: for measurement tests without a robot. -->
<mujoco model="free_camera_disc">
  <include file="common.xml"/>
  <include file="free_camera.xml"/>
  <include file="../targets/disc.xml"/>
</mujoco>
