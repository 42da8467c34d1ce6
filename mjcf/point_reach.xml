<!-- point_reach: a debug task. A 1 kg point mass on two slide joints in a 1 m x 1 m arena,
     velocity-servoed; the goal is a target disc (a mocap body). Not a Panda task. -->
<mujoco model="point_reach">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.01" gravity="0 0 0"/>
  <visual>
    <global offwidth="320" offheight="240"/>
  </visual>
  <worldbody>
    <light pos="0 0 2" dir="0 0 -1"/>
    <camera name="top" pos="0 0 1.6" xyaxes="1 0 0 0 1 0"/>
    <geom name="arena" type="plane" size="0.6 0.6 0.01" rgba="0.85 0.85 0.8 1" contype="0" conaffinity="0"/>
    <body name="point" pos="0 0 0.02">
      <joint name="x" type="slide" axis="1 0 0" range="-0.5 0.5" damping="0"/>
      <joint name="y" type="slide" axis="0 1 0" range="-0.5 0.5" damping="0"/>
      <geom name="point" type="sphere" size="0.02" mass="1" rgba="0.2 0.3 0.9 1" contype="0" conaffinity="0"/>
      <site name="point" size="0.005"/>
    </body>
    <body name="target" mocap="true" pos="0.3 0.3 0.001">
      <geom name="target" type="cylinder" size="0.05 0.001" rgba="0.9 0.2 0.2 0.5" contype="0" conaffinity="0"/>
    </body>
  </worldbody>
  <actuator>
    <velocity name="vx" joint="x" kv="20" ctrlrange="-1 1"/>
    <velocity name="vy" joint="y" kv="20" ctrlrange="-1 1"/>
  </actuator>
</mujoco>
