<!-- Pan-tilt unit (camera `camera`) and the 4-point target (mocap body `target`, moved by the
     scenario's trajectory). The pan-tilt base is the world frame. -->
<mujoco model="pan_tilt_four_points">
  <include file="common.xml"/>
  <include file="../pan_tilt.xml"/>
  <include file="../targets/four_points.xml"/>
</mujoco>
