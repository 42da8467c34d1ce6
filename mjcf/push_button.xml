<!-- push_button: the Panda and a push button. The housing (8 x 8 x 4 cm) is a mocap body placed
     on the table per reset; the cap (r 2 cm, 1 cm proud of the housing) rides on a spring-loaded
     slide joint pointing down (0 = up, 8 mm travel to the housing top; the spring is preloaded so
     the cap rests at 0). RLBench: pressed when the joint moved more than 3 mm.
     See src/env/tasks/push_button.rs. -->
<mujoco model="push_button">
  <include file="scene.xml"/>
  <include file="panda.xml"/>
  <worldbody>
    <!-- `task`, the default render camera: fixed beside the table, turned to the button. -->
    <camera name="task" pos="0.85 -0.6 0.45" mode="targetbody" target="button_base"/>
    <body name="button_base" mocap="true" pos="0.45 0 0">
      <geom name="housing" type="box" pos="0 0 0.02" size="0.04 0.04 0.02" rgba="0.35 0.35 0.38 1"/>
      <body name="button" pos="0 0 0.04">
        <joint name="button" type="slide" axis="0 0 -1" range="0 0.008" stiffness="300" springref="-0.003" damping="2" solreflimit="0.005 1"/>
        <geom name="button_cap" type="cylinder" size="0.02 0.01" mass="0.02" rgba="0.85 0.1 0.1 1"/>
        <site name="button_top" pos="0 0 0.01" size="0.004"/>
      </body>
    </body>
  </worldbody>
  <contact>
    <exclude body1="button_base" body2="button"/>
  </contact>
</mujoco>
