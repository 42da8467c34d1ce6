<!-- reach_target: the Panda and a target sphere (r 0.025 m, RLBench's size; a mocap body placed
     per reset, no collision). See src/env/tasks/reach_target.rs. -->
<mujoco model="reach_target">
  <include file="scene.xml"/>
  <include file="panda.xml"/>
  <worldbody>
    <!-- `task`, the default render camera: the arm and the target, turned to the target. -->
    <camera name="task" pos="0.95 -0.75 0.75" mode="targetbody" target="target"/>
    <body name="target" mocap="true" pos="0.45 0 0.3">
      <geom name="target" type="sphere" size="0.025" rgba="0.9 0.15 0.15 0.6" contype="0" conaffinity="0"/>
      <site name="target" size="0.004" rgba="1 0 0 1"/>
    </body>
  </worldbody>
</mujoco>
