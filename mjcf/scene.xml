<!-- Shared scene pieces for every Panda task: the table (its top is the plane z = 0, where the
     robot base stands), the floor below it, lights, the rendering camera `overview`, and the
     offscreen framebuffer size. Included by the task scenes next to panda.xml. -->
<mujoco>
  <compiler angle="radian" autolimits="true"/>
  <visual>
    <global offwidth="640" offheight="480"/>
    <quality shadowsize="2048"/>
  </visual>
  <asset>
    <texture name="floor_grid" type="2d" builtin="checker" rgb1="0.55 0.57 0.6" rgb2="0.45 0.47 0.5" width="256" height="256"/>
    <material name="floor" texture="floor_grid" texrepeat="6 6"/>
    <material name="table" rgba="0.72 0.6 0.45 1"/>
  </asset>
  <worldbody>
    <light name="key" pos="0.6 -0.8 2.2" dir="-0.2 0.35 -1" diffuse="0.75 0.75 0.75" castshadow="true"/>
    <light name="fill" pos="-0.6 0.8 2.0" dir="0.4 -0.3 -1" diffuse="0.35 0.35 0.35" castshadow="false"/>
    <camera name="overview" pos="1.55 -1.15 0.85" xyaxes="0.7071 0.7071 0 -0.2961 0.2961 0.9081"/>
    <geom name="floor" type="plane" pos="0 0 -0.75" size="3 3 0.05" material="floor"/>
    <geom name="table" type="box" pos="0.45 0 -0.025" size="0.6 0.75 0.025" material="table"/>
    <geom name="table_leg_1" type="box" pos="-0.1 -0.7 -0.3875" size="0.03 0.03 0.3375" material="table" contype="0" conaffinity="0"/>
    <geom name="table_leg_2" type="box" pos="-0.1 0.7 -0.3875" size="0.03 0.03 0.3375" material="table" contype="0" conaffinity="0"/>
    <geom name="table_leg_3" type="box" pos="1.0 -0.7 -0.3875" size="0.03 0.03 0.3375" material="table" contype="0" conaffinity="0"/>
    <geom name="table_leg_4" type="box" pos="1.0 0.7 -0.3875" size="0.03 0.03 0.3375" material="table" contype="0" conaffinity="0"/>
  </worldbody>
</mujoco>
