<!-- toilet_seat_down: the Panda and a toilet (pedestal, bowl, fixed seat ring, and a lid on a
     hinge at the back). The toilet is a mocap body placed per reset; in its frame the front is +x.
     The lid hinge angle is 0 closed and 1.8 rad up; the lid starts up, leaning back against the
     stop at 1.8 rad. Its centre of mass passes over the hinge at 1.504 rad (the balance point):
     pushed past it, gravity closes the lid, slowed by the hinge damping.
     RLBench: success when the hinge moved more than 1.7 rad. See src/env/tasks/toilet_seat_down.rs. -->
<mujoco model="toilet_seat_down">
  <include file="scene.xml"/>
  <include file="panda.xml"/>
  <default>
    <default class="toilet">
      <geom type="box" rgba="0.93 0.93 0.95 1"/>
    </default>
  </default>
  <worldbody>
    <!-- `task`, the default render camera: from the table's far side, turned to the toilet,
         with the arm behind it. -->
    <camera name="task" pos="1.05 -0.45 0.6" mode="targetbody" target="toilet"/>
    <body name="toilet" mocap="true" pos="0.5 0 0" childclass="toilet">
      <geom name="pedestal" pos="0 0 0.05" size="0.06 0.05 0.05"/>
      <geom name="bowl" pos="0 0 0.12" size="0.1 0.08 0.02"/>
      <geom name="seat_front" pos="0.085 0 0.145" size="0.015 0.075 0.005" rgba="0.85 0.85 0.88 1"/>
      <geom name="seat_back" pos="-0.075 0 0.145" size="0.015 0.075 0.005" rgba="0.85 0.85 0.88 1"/>
      <geom name="seat_left" pos="0.005 0.06 0.145" size="0.065 0.015 0.005" rgba="0.85 0.85 0.88 1"/>
      <geom name="seat_right" pos="0.005 -0.06 0.145" size="0.065 0.015 0.005" rgba="0.85 0.85 0.88 1"/>
      <geom name="hinge_block" pos="-0.095 0 0.153" size="0.008 0.04 0.006" rgba="0.7 0.7 0.72 1"/>
      <body name="lid" pos="-0.09 0 0.156">
        <joint name="lid" type="hinge" axis="0 -1 0" range="0 1.8" damping="0.02" solreflimit="0.004 1"/>
        <geom name="lid" pos="0.09 0 0.006" size="0.09 0.075 0.006" mass="0.25" rgba="0.97 0.97 1 1"/>
        <site name="lid_edge" pos="0.18 0 0.012" size="0.004"/>
      </body>
    </body>
  </worldbody>
  <contact>
    <exclude body1="toilet" body2="lid"/>
  </contact>
</mujoco>
