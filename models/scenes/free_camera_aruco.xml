<!-- Free-flying camera (mocap) and the aruco target: for measurement tests without a robot. -->
<mujoco model="free_camera_aruco">
  <include file="common.xml"/>
  <include file="free_camera.xml"/>
  <include file="../targets/aruco.xml"/>
</mujoco>
