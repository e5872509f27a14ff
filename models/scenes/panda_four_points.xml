<!-- Panda (eye-in-hand camera `camera`) and the four_points target (mocap body `target`, placed by the
     scenario). The robot base is the world frame. -->
<mujoco model="panda_four_points">
  <include file="common.xml"/>
  <include file="../panda.xml"/>
  <include file="../targets/four_points.xml"/>
</mujoco>
