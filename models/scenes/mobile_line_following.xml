<!-- Corridor for the mobile base (`../mobile_base.xml`): a light floor 12 m x 3 m with a dark line
     4 cm wide along the world x axis (y = 0, from x = -2 to 10 m) to follow, and two walls 1.5 m to
     each side. The floor is a box whose top face is 2 mm above the shared floor plane (the wheels
     and casters roll on it); the line is painted 1 mm above it (visual only). -->
<mujoco model="mobile_line_following">
  <include file="common.xml"/>
  <include file="../mobile_base.xml"/>
  <worldbody>
    <geom name="corridor_floor" type="box" size="6 1.5 0.001" pos="4 0 0.001" rgba="0.78 0.78 0.76 1"/>
    <geom name="floor_line" type="box" size="6 0.02 0.0005" pos="4 0 0.0025" contype="0" conaffinity="0"
          rgba="0.08 0.08 0.1 1"/>
    <geom name="left_wall" type="box" size="6 0.02 0.4" pos="4 1.52 0.4" contype="0" conaffinity="0"
          rgba="0.7 0.74 0.8 1"/>
    <geom name="right_wall" type="box" size="6 0.02 0.4" pos="4 -1.52 0.4" contype="0" conaffinity="0"
          rgba="0.7 0.74 0.8 1"/>
  </worldbody>
</mujoco>
