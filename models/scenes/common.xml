<!-- Shared scene dressing: lights, floor, sky. Included by every scene in this folder. -->
<mujoco model="common">
  <visual>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.5 0.5 0.5" specular="0 0 0"/>
    <global offwidth="1280" offheight="960"/>
    <quality numslices="128"/>
  </visual>
  <asset>
    <texture name="floor_grid" type="2d" builtin="checker" rgb1="0.55 0.58 0.62" rgb2="0.45 0.48 0.52"
             width="256" height="256"/>
    <material name="floor_grid" texture="floor_grid" texrepeat="8 8" reflectance="0"/>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.75 0.85 0.95" rgb2="0.45 0.5 0.55"
             width="256" height="256"/>
  </asset>
  <worldbody>
    <light name="key" pos="1 -1 3" dir="-0.3 0.3 -1" diffuse="0.6 0.6 0.6" castshadow="false"/>
    <light name="fill" pos="-1 1 3" dir="0.3 -0.3 -1" diffuse="0.3 0.3 0.3" castshadow="false"/>
    <geom name="floor" type="plane" size="3 3 0.05" material="floor_grid"/>
  </worldbody>
</mujoco>
