<!-- Franka Emika Panda with its parallel gripper, written from published facts (see
     /work/shared/reference/robot-and-tasks.md): the modified-DH chain as body frames, the published
     joint ranges, masses and inertias (Gaz et al.), capsule collision geometry, box fingers.
     MuJoCo 2.2.2 syntax. Base frame = world origin, on the table top (z = 0).

     Actuation (RLBench-style joint velocity control, see src/env/panda.rs):
     - joint1..joint7: velocity servos (kv below), force-limited by the published torques
       (87 Nm J1-J4, 12 Nm J5-J7); ctrlrange is the published velocity limit. panda.rs writes the
       targets (a fraction of the limit) and adds gravity compensation through qfrc_applied.
     - gripper: one position servo on finger_left (0..0.04 m), force-limited to 70 N;
       finger_right follows through an equality joint constraint.
     Timestep 2 ms, semi-implicit Euler; panda.rs runs 25 substeps per 0.05 s action. The servo
     gains are kept where explicit integration of the servo damping is stable (kv dt / I well below
     2 even for the lightest wrist inertia, armature included); the implicit integrator of 2.2
     allows stiffer gains but costs 3x per step.

     Collision: robot geoms have contype 2 / conaffinity 1, so they touch the table and task
     objects (contype 1) but not each other (arm self-collision is not modelled). The link1 capsule
     is shortened at its base end so that it clears the mounting surface. The COM sites are used by
     panda.rs for gravity compensation and must sit at the inertial positions. -->
<mujoco model="panda">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="Euler"/>
  <default>
    <default class="panda">
      <joint type="hinge" axis="0 0 1" armature="0.1" damping="0"/>
      <geom type="capsule" contype="2" conaffinity="1" condim="3" rgba="0.92 0.92 0.92 1"/>
      <site group="4" size="0.004" rgba="1 0 0 1"/>
      <default class="panda_finger">
        <joint type="slide" axis="0 1 0" range="0 0.04" armature="0.001" damping="150"/>
        <geom type="box" rgba="0.25 0.25 0.25 1"/>
        <default class="panda_pad">
          <geom condim="4" friction="1.5 0.01 0.0002" solref="0.004 1" solimp="0.95 0.99 0.001" rgba="0.1 0.1 0.1 1"/>
        </default>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="link0" childclass="panda">
      <inertial pos="-0.041018 -0.00014 0.049974" mass="0.629769" fullinertia="0.00315 0.00388 0.004285 8.29e-7 0.00015 8.23e-6"/>
      <geom name="link0_c" fromto="-0.09 0 0.06 -0.06 0 0.06" size="0.06"/>
      <geom name="link0_base" type="cylinder" pos="0 0 0.04" size="0.09 0.04" contype="0" conaffinity="0"/>
      <body name="link1" pos="0 0 0.333">
        <inertial pos="0.003875 0.002081 -0.04762" mass="4.970684" fullinertia="0.70337 0.70661 0.009117 -1.39e-4 0.006772 0.019169"/>
        <joint name="joint1" armature="0.2" range="-2.8973 2.8973"/>
        <geom name="link1_c" fromto="0 0 -0.26 0 0 -0.05" size="0.06"/>
        <site name="link1_com" pos="0.003875 0.002081 -0.04762"/>
        <body name="link2" quat="1 -1 0 0">
          <inertial pos="-0.003141 -0.02872 0.003495" mass="0.646926" fullinertia="0.007962 0.02811 0.025995 -0.003925 0.010254 7.04e-4"/>
          <joint name="joint2" armature="0.2" range="-1.7628 1.7628"/>
          <geom name="link2_c" fromto="0 0 -0.06 0 0 0.06" size="0.06"/>
          <site name="link2_com" pos="-0.003141 -0.02872 0.003495"/>
          <body name="link3" pos="0 -0.316 0" quat="1 1 0 0">
            <inertial pos="0.027518 0.039252 -0.066502" mass="3.228604" fullinertia="0.037242 0.036155 0.01083 -0.004761 -0.011396 -0.012805"/>
            <joint name="joint3" armature="0.2" range="-2.8973 2.8973"/>
            <geom name="link3_c" fromto="0 0 -0.22 0 0 -0.07" size="0.06"/>
            <site name="link3_com" pos="0.027518 0.039252 -0.066502"/>
            <body name="link4" pos="0.0825 0 0" quat="1 1 0 0">
              <inertial pos="-0.05317 0.104419 0.027454" mass="3.587895" fullinertia="0.025853 0.019552 0.028323 0.007796 -0.001332 0.008641"/>
              <joint name="joint4" armature="0.2" range="-3.0718 -0.0698"/>
              <geom name="link4_c" fromto="0 0 -0.06 0 0 0.06" size="0.06"/>
              <site name="link4_com" pos="-0.05317 0.104419 0.027454"/>
              <body name="link5" pos="-0.0825 0.384 0" quat="1 -1 0 0">
                <inertial pos="-0.011953 0.041065 -0.038437" mass="1.225946" fullinertia="0.035549 0.029474 0.008627 -0.002117 -0.004037 2.29e-4"/>
                <joint name="joint5" range="-2.8973 2.8973"/>
                <geom name="link5_c1" fromto="0 0 -0.31 0 0 -0.21" size="0.06"/>
                <geom name="link5_c2" fromto="0 0.08 -0.2 0 0.08 -0.06" size="0.025"/>
                <site name="link5_com" pos="-0.011953 0.041065 -0.038437"/>
                <body name="link6" quat="1 1 0 0">
                  <inertial pos="0.060149 -0.014117 -0.010517" mass="1.666555" fullinertia="0.001964 0.004354 0.005433 1.09e-4 -0.001158 3.41e-4"/>
                  <joint name="joint6" range="-0.0175 3.7525"/>
                  <geom name="link6_c" fromto="0 0 -0.07 0 0 0.01" size="0.05"/>
                  <site name="link6_com" pos="0.060149 -0.014117 -0.010517"/>
                  <body name="link7" pos="0.088 0 0" quat="1 1 0 0">
                    <inertial pos="0.010517 -0.004252 0.061597" mass="0.735522" fullinertia="0.012516 0.010027 0.004815 -4.28e-4 -0.001196 -7.41e-4"/>
                    <joint name="joint7" range="-2.8973 2.8973"/>
                    <geom name="link7_c" fromto="0 0 -0.06 0 0 0.08" size="0.04"/>
                    <site name="link7_com" pos="0.010517 -0.004252 0.061597"/>
                    <site name="flange" pos="0 0 0.107"/>
                    <body name="hand" pos="0 0 0.107" quat="0.9238795 0 0 -0.3826834">
                      <inertial pos="-0.01 0 0.03" mass="0.73" diaginertia="0.001 0.0025 0.0017"/>
                      <geom name="hand_c" fromto="0 -0.09 0.03 0 0.09 0.03" size="0.028"/>
                      <site name="hand_com" pos="-0.01 0 0.03"/>
                      <site name="tcp" pos="0 0 0.1034"/>
                      <body name="finger_left" pos="0 0 0.0584" childclass="panda_finger">
                        <inertial pos="0 0 0" mass="0.015" diaginertia="2.375e-6 2.375e-6 7.5e-7"/>
                        <joint name="finger_left"/>
                        <geom name="finger_left_c" pos="0 0.011 0.016" size="0.01 0.007 0.016"/>
                        <geom name="pad_left" class="panda_pad" pos="0 0.004 0.045" size="0.009 0.004 0.012"/>
                        <site name="finger_left_com" pos="0 0 0"/>
                      </body>
                      <body name="finger_right" pos="0 0 0.0584" quat="0 0 0 1" childclass="panda_finger">
                        <inertial pos="0 0 0" mass="0.015" diaginertia="2.375e-6 2.375e-6 7.5e-7"/>
                        <joint name="finger_right"/>
                        <geom name="finger_right_c" pos="0 0.011 0.016" size="0.01 0.007 0.016"/>
                        <geom name="pad_right" class="panda_pad" pos="0 0.004 0.045" size="0.009 0.004 0.012"/>
                        <site name="finger_right_com" pos="0 0 0"/>
                      </body>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <equality>
    <joint name="finger_coupling" joint1="finger_right" joint2="finger_left" polycoef="0 1 0 0 0" solref="0.005 1"/>
  </equality>

  <actuator>
    <velocity name="joint1" joint="joint1" kv="100" ctrlrange="-2.175 2.175" forcerange="-87 87"/>
    <velocity name="joint2" joint="joint2" kv="100" ctrlrange="-2.175 2.175" forcerange="-87 87"/>
    <velocity name="joint3" joint="joint3" kv="100" ctrlrange="-2.175 2.175" forcerange="-87 87"/>
    <velocity name="joint4" joint="joint4" kv="100" ctrlrange="-2.175 2.175" forcerange="-87 87"/>
    <velocity name="joint5" joint="joint5" kv="15" ctrlrange="-2.61 2.61" forcerange="-12 12"/>
    <velocity name="joint6" joint="joint6" kv="15" ctrlrange="-2.61 2.61" forcerange="-12 12"/>
    <velocity name="joint7" joint="joint7" kv="15" ctrlrange="-2.61 2.61" forcerange="-12 12"/>
    <position name="gripper" joint="finger_left" kp="2000" ctrlrange="0 0.04" forcerange="-70 70"/>
  </actuator>
</mujoco>
