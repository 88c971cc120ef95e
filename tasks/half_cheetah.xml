<!-- Half cheetah: a planar two-legged runner (torso with head, back and front thigh, shin and foot).

     Physics match gymnasium's HalfCheetah-v5 (capsule sizes, total mass 14 kg spread by geom volume, per-joint
     stiffness, damping and ranges, armature 0.1, soft joint limits, contact solref/solimp, friction 0.4,
     gears 120/90/60/120/60/30, Euler at 10 ms): tests/test_tasks_locomotion.py compares the compiled constants
     and state-synced trajectories. Every geom of the robot can touch the floor and none touches another: the
     robot's geoms have contype 1 and conaffinity 0, the floor conaffinity 1.
     The root is three joints in the x-z plane: rootx and rootz slide (both start at 0, so qpos[rootz] is the
     torso's height change from 0.7), rooty hinges. Angles are in radians.
     The look (materials, light) comes from common.xml and carries no physics.
-->
<mujoco model="half_cheetah">
  <include file="common.xml"/>
  <compiler angle="radian" inertiafromgeom="true"/>
  <option timestep="0.01" gravity="0 0 -9.81"/>

  <default>
    <joint type="hinge" axis="0 1 0" armature="0.1" damping="0.01" stiffness="8"
           solreflimit="0.02 1" solimplimit="0 0.8 0.03"/>
    <!-- gymnasium scales its model to 14 kg with settotalmass, which mujoco 4 deprecates (a warning at every
         load); the density 14 kg / 0.0211837 m³ (the geoms' total volume) gives the same masses and inertias. -->
    <geom type="capsule" size="0.046" density="660.8849500774735" contype="1" conaffinity="0" condim="3"
          friction="0.4 0.1 0.1" solref="0.02 1" solimp="0 0.8 0.01" material="body"/>
    <motor ctrlrange="-1 1"/>
    <default class="root">
      <joint armature="0" damping="0" stiffness="0" limited="false"/>
    </default>
    <default class="lower_leg">
      <geom material="pole"/>
    </default>
  </default>

  <worldbody>
    <light name="light" pos="0 0 1.3" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="40 40 40" conaffinity="1" material="grid"/>

    <body name="torso" pos="0 0 0.7">
      <joint name="rootx" class="root" type="slide" axis="1 0 0"/>
      <joint name="rootz" class="root" type="slide" axis="0 0 1"/>
      <joint name="rooty" class="root" type="hinge" axis="0 1 0"/>
      <geom name="torso" fromto="-0.5 0 0 0.5 0 0"/>
      <geom name="head" pos="0.6 0 0.1" axisangle="0 1 0 0.87" size="0.046 0.15"/>

      <body name="bthigh" pos="-0.5 0 0">
        <joint name="bthigh" range="-0.52 1.05" stiffness="240" damping="6"/>
        <geom name="bthigh" pos="0.1 0 -0.13" axisangle="0 1 0 -3.8" size="0.046 0.145"/>
        <body name="bshin" pos="0.16 0 -0.25">
          <joint name="bshin" range="-0.785 0.785" stiffness="180" damping="4.5"/>
          <geom name="bshin" class="lower_leg" pos="-0.14 0 -0.07" axisangle="0 1 0 -2.03" size="0.046 0.15"/>
          <body name="bfoot" pos="-0.28 0 -0.14">
            <joint name="bfoot" range="-0.4 0.785" stiffness="120" damping="3"/>
            <geom name="bfoot" class="lower_leg" pos="0.03 0 -0.097" axisangle="0 1 0 -0.27" size="0.046 0.094"/>
          </body>
        </body>
      </body>

      <body name="fthigh" pos="0.5 0 0">
        <joint name="fthigh" range="-1 0.7" stiffness="180" damping="4.5"/>
        <geom name="fthigh" pos="-0.07 0 -0.12" axisangle="0 1 0 0.52" size="0.046 0.133"/>
        <body name="fshin" pos="-0.14 0 -0.24">
          <joint name="fshin" range="-1.2 0.87" stiffness="120" damping="3"/>
          <geom name="fshin" class="lower_leg" pos="0.065 0 -0.09" axisangle="0 1 0 -0.6" size="0.046 0.106"/>
          <body name="ffoot" pos="0.13 0 -0.18">
            <joint name="ffoot" range="-0.5 0.5" stiffness="60" damping="1.5"/>
            <geom name="ffoot" class="lower_leg" pos="0.045 0 -0.07" axisangle="0 1 0 -0.6" size="0.046 0.07"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor name="bthigh" joint="bthigh" gear="120"/>
    <motor name="bshin" joint="bshin" gear="90"/>
    <motor name="bfoot" joint="bfoot" gear="60"/>
    <motor name="fthigh" joint="fthigh" gear="120"/>
    <motor name="fshin" joint="fshin" gear="60"/>
    <motor name="ffoot" joint="ffoot" gear="30"/>
  </actuator>
</mujoco>
