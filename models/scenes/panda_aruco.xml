<!-- Panda (eye-in-hand camera `camera`) and the aruco target (mocap body `target`, placed by the
     scenario). The robot base is the world frame. -->
<mujoco model="panda_aruco">
  <include file="common.xml"/>
  <include file="../panda.xml"/>
  <include file="../targets/aruco.xml"/>
</mujoco>
