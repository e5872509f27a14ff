<!-- Panda (eye-in-hand camera `camera`) and the square target (mocap body `target`, placed by the
     scenario). The robot base is the world frame. -->
<mujoco model="panda_square">
  <include file="common.xml"/>
  <include file="../panda.xml"/>
  <include file="../targets/square.xml"/>
</mujoco>
