<!-- Hopper: a one-legged planar robot (torso, thigh, leg, foot) that should hop forward without falling.

     Physics match gymnasium's Hopper-v5 (capsule sizes and density 1000, joint ranges, damping 1 and armature 1
     on the leg joints, none on the root, contact margin, solref/solimp, frictions, gear 200, RK4 at 2 ms):
     tests/test_tasks_locomotion.py compares the compiled constants and 200-step trajectories.
     The root is three joints in the x-z plane: rootx and rootz slide, rooty hinges. rootz's reference is 1.25,
     the torso's standing height, so qpos[rootz] is the torso's world height (1.25 at rest, not 0).
     Body frames sit where gymnasium's do (the torso at its middle, each joint offset inside its body), so the
     compiled constants equal gymnasium's to about 1e-16: its file spells 0.2 as 0.19999999999999996 and the like,
     leftovers of a generator, and the round numbers here differ from those in the last bit only.
     Angles are in degrees. The look (materials, light) comes from common.xml and carries no physics.
-->
<mujoco model="hopper">
  <include file="common.xml"/>
  <compiler angle="degree" inertiafromgeom="true"/>
  <option timestep="0.002" integrator="RK4"/>

  <default>
    <joint type="hinge" axis="0 -1 0" armature="1" damping="1"/>
    <geom type="capsule" contype="1" conaffinity="1" condim="1" margin="0.001" solimp="0.8 0.8 0.01"
          solref="0.02 1" friction="0.9" material="body"/>
    <motor gear="200" ctrlrange="-1 1"/>
    <default class="root">
      <joint armature="0" damping="0" stiffness="0" limited="false"/>
    </default>
  </default>

  <worldbody>
    <light name="light" pos="0 0 1.3" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="20 20 0.125" condim="3" friction="1 0.005 0.0001" material="grid"/>

    <body name="torso" pos="0 0 1.25">
      <joint name="rootx" class="root" type="slide" axis="1 0 0" pos="0 0 -1.25"/>
      <joint name="rootz" class="root" type="slide" axis="0 0 1" pos="0 0 -1.25" ref="1.25"/>
      <joint name="rooty" class="root" type="hinge" axis="0 1 0"/>
      <geom name="torso" size="0.05 0.2"/>

      <body name="thigh" pos="0 0 -0.2">
        <joint name="thigh" range="-150 0"/>
        <geom name="thigh" pos="0 0 -0.225" size="0.05 0.225"/>

        <body name="leg" pos="0 0 -0.7">
          <joint name="leg" pos="0 0 0.25" range="-150 0"/>
          <geom name="leg" size="0.04 0.25"/>

          <body name="foot" pos="0.13 0 -0.35">
            <joint name="foot" pos="-0.13 0 0.1" range="-45 45"/>
            <!-- Lies along x: the capsule's z axis turned by -90 degrees about y. -->
            <geom name="foot" pos="-0.065 0 0.1" euler="0 -90 0" size="0.06 0.195" friction="2"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor name="thigh" joint="thigh"/>
    <motor name="leg" joint="leg"/>
    <motor name="foot" joint="foot"/>
  </actuator>
</mujoco>
