<!-- Corridor for the mobile base (`../mobile_base.xml`) with a line to follow at the foot of the left
     wall: a dark strip 4 cm wide on the floor (geom `wall_line`, visual only) along the world x axis at
     y = 0.3 m, from x = -2 to 10 m, against the left wall (its face at y = 0.33 m); the right wall
     stands at y = -1.5 m. The floor is a light box 12 m x 2 m whose top is 2 mm above the shared floor
     plane (the wheels roll on it); the strip is 1 mm above it. -->
<mujoco model="mobile_wall_line">
  <include file="common.xml"/>
  <include file="../mobile_base.xml"/>
  <worldbody>
    <geom name="corridor_floor" type="box" size="6 1 0.001" pos="4 -0.6 0.001" rgba="0.78 0.78 0.76 1"/>
    <geom name="wall_line" type="box" size="6 0.02 0.0005" pos="4 0.3 0.0025" contype="0" conaffinity="0"
          rgba="0.08 0.08 0.1 1"/>
    <geom name="left_wall" type="box" size="6 0.02 0.4" pos="4 0.35 0.4" contype="0" conaffinity="0"
          rgba="0.7 0.74 0.8 1"/>
    <geom name="right_wall" type="box" size="6 0.02 0.4" pos="4 -1.52 0.4" contype="0" conaffinity="0"
          rgba="0.7 0.74 0.8 1"/>
  </worldbody>
</mujoco>
