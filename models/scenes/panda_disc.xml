<!-- Panda (eye-in-hand camera `camera`) and the disc target (mocap body `target`, placed by the
     scenario). The robot base is the world frame. -->
<mujoco model="panda_disc">
  <include file="common.xml"/>
  <include file="../panda.xml"/>
  <include file="../targets/disc.xml"/>
</mujoco>
