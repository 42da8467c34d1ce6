<!-- open_drawer: the Panda and a cabinet (30 x 30 x 53 cm) with three drawers on slide joints,
     each with a bar handle: a smooth round bar (12 mm, rounded end) 5.4 cm out of the panel,
     along the pull direction and without a knob, so that only fingers squeezing it pull the
     drawer (by friction) and open fingers slide off its end, like RLBench's bar handle. The cabinet is a mocap body placed
     per reset; in its frame the drawers open towards -x. Slides: 0 closed .. 0.2 m out, damped
     and with friction loss so that a drawer stays where it is left.
     RLBench: success when the bottom drawer moved more than 0.15 m. See src/env/tasks/open_drawer.rs. -->
<mujoco model="open_drawer">
  <include file="scene.xml"/>
  <include file="panda.xml"/>
  <default>
    <default class="cabinet">
      <geom type="box" rgba="0.55 0.42 0.3 1"/>
      <default class="drawer">
        <joint type="slide" axis="-1 0 0" range="0 0.2" damping="5" frictionloss="1.5"/>
        <geom rgba="0.66 0.52 0.38 1"/>
        <default class="tray">
          <geom contype="0" conaffinity="0" mass="0.1" rgba="0.6 0.47 0.34 1"/>
        </default>
        <default class="handle">
          <geom mass="0.02" rgba="0.75 0.75 0.78 1"/>
        </default>
      </default>
    </default>
  </default>
  <worldbody>
    <body name="cabinet" mocap="true" pos="0.72 0 0" childclass="cabinet">
      <!-- `task`, the default render camera: the drawer fronts, the bottom handle and the hand
           from the robot's side, moving with the cabinet. -->
      <camera name="task" pos="-0.75 0.75 0.4" xyaxes="-0.8321 -0.5547 0 0.1646 -0.2468 0.9550"/>
      <geom name="cabinet_left" pos="0 0.145 0.265" size="0.15 0.005 0.265"/>
      <geom name="cabinet_right" pos="0 -0.145 0.265" size="0.15 0.005 0.265"/>
      <geom name="cabinet_back" pos="0.145 0 0.265" size="0.005 0.14 0.265"/>
      <geom name="cabinet_top" pos="0 0 0.525" size="0.15 0.15 0.005"/>
      <geom name="cabinet_plinth" pos="0 0 0.02" size="0.15 0.15 0.02"/>
      <geom name="shelf_1" pos="0 0 0.2" size="0.14 0.14 0.003"/>
      <geom name="shelf_2" pos="0 0 0.36" size="0.14 0.14 0.003"/>
      <body name="drawer_bottom" pos="-0.15 0 0.12" childclass="drawer">
        <joint name="drawer_bottom"/>
        <geom name="drawer_bottom_front" pos="0.01 0 0" size="0.01 0.135 0.075" mass="0.4"/>
        <geom class="tray" pos="0.14 0 -0.065" size="0.12 0.13 0.005"/>
        <geom class="handle" name="drawer_bottom_handle" type="capsule" fromto="-0.006 0 0 -0.054 0 0" size="0.006"/>
        <site name="drawer_bottom_handle" pos="-0.045 0 0" size="0.004"/>
      </body>
      <body name="drawer_middle" pos="-0.15 0 0.28" childclass="drawer">
        <joint name="drawer_middle"/>
        <geom name="drawer_middle_front" pos="0.01 0 0" size="0.01 0.135 0.075" mass="0.4"/>
        <geom class="tray" pos="0.14 0 -0.065" size="0.12 0.13 0.005"/>
        <geom class="handle" name="drawer_middle_handle" type="capsule" fromto="-0.006 0 0 -0.054 0 0" size="0.006"/>
      </body>
      <body name="drawer_top" pos="-0.15 0 0.44" childclass="drawer">
        <joint name="drawer_top"/>
        <geom name="drawer_top_front" pos="0.01 0 0" size="0.01 0.135 0.075" mass="0.4"/>
        <geom class="tray" pos="0.14 0 -0.065" size="0.12 0.13 0.005"/>
        <geom class="handle" name="drawer_top_handle" type="capsule" fromto="-0.006 0 0 -0.054 0 0" size="0.006"/>
      </body>
    </body>
  </worldbody>
  <contact>
    <exclude body1="cabinet" body2="drawer_bottom"/>
    <exclude body1="cabinet" body2="drawer_middle"/>
    <exclude body1="cabinet" body2="drawer_top"/>
  </contact>
</mujoco>
