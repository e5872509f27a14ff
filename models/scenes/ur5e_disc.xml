<!-- UR5e (eye-in-hand camera `camera`) and the disc target (mocap body `target`). -->
<mujoco model="ur5e_disc">
  <include file="common.xml"/>
  <include file="../ur5e.xml"/>
  <include file="../targets/disc.xml"/>
</mujoco>
