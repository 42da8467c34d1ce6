<!-- pick_and_lift: the Panda, a 5 cm block (0.1 kg) on the table and a success sphere
     (r 0.04 m, a mocap body without collision). RLBench: success when the block is grasped and
     inside the sphere. See src/env/tasks/pick_and_lift.rs.
     MuJoCo's soft friction lets a squeezed block creep down through the pads (about 2 mm/s
     under its own weight); the noslip solver (2 iterations; 1 drops the block) removes the creep, so a held block stays where
     the fingers hold it. -->
<mujoco model="pick_and_lift">
  <include file="scene.xml"/>
  <include file="panda.xml"/>
  <option noslip_iterations="2"/>
  <worldbody>
    <!-- `task`, the default render camera: the block's area and the sphere's boundary. -->
    <camera name="task" pos="1.25 -0.85 0.6" xyaxes="0.7498 0.6616 0 -0.2441 0.2767 0.9294"/>
    <body name="block" pos="0.5 0 0.025">
      <freejoint name="block"/>
      <geom name="block" type="box" size="0.025 0.025 0.025" mass="0.1" condim="4" friction="1 0.01 0.0002" rgba="0.2 0.45 0.85 1"/>
    </body>
    <body name="success" mocap="true" pos="0.5 0 0.25">
      <geom name="success" type="sphere" size="0.04" contype="0" conaffinity="0" rgba="0.2 0.8 0.3 0.3"/>
    </body>
  </worldbody>
</mujoco>
