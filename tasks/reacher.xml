<!-- Reacher: a two-link planar arm that brings its fingertip to a target on a table.

     Physics match gymnasium's Reacher-v5 (sizes, densities, damping, armature, joint ranges, gear, RK4 at 10 ms):
     tests/test_tasks_locomotion.py compares the compiled constants and 200-step trajectories.
     The target is not a free body but a point on two slide joints whose positions are the target's world x, y
     (the bodies sit at x = 0.1, y = -0.1 and the joints' reference positions are those same numbers).
     The sites mark the fingertip and the target; reacher.py computes their positions from qpos with the arm's
     planar kinematics (link lengths read from this model), not from sensors, because MuJoCo's sensors after mj_step
     describe the state one physics step earlier (see Reacher's docstring). Nothing here collides: every geom has
     contype 0. The look (materials, light) comes from common.xml and carries no physics.
-->
<mujoco model="reacher">
  <include file="common.xml"/>
  <compiler angle="radian" inertiafromgeom="true"/>
  <option timestep="0.01" integrator="RK4" gravity="0 0 -9.81"/>

  <default>
    <joint type="hinge" axis="0 0 1" armature="1" damping="1"/>
    <geom contype="0" friction="1 0.1 0.1"/>
    <site size="0.005" group="4"/>
    <default class="arm">
      <geom type="capsule" size="0.01" material="pole"/>
    </default>
    <default class="wall">
      <geom type="capsule" size="0.02" conaffinity="0" material="rail"/>
    </default>
    <default class="target">
      <joint type="slide" armature="0" damping="0" stiffness="0" range="-0.27 0.27"/>
    </default>
  </default>

  <worldbody>
    <light name="light" pos="0 0 2"/>
    <geom name="table" type="plane" size="1 1 10" conaffinity="0" material="grid"/>
    <geom name="wall_south" class="wall" fromto="-0.3 -0.3 0.01  0.3 -0.3 0.01"/>
    <geom name="wall_east" class="wall" fromto=" 0.3 -0.3 0.01  0.3  0.3 0.01"/>
    <geom name="wall_north" class="wall" fromto="-0.3  0.3 0.01  0.3  0.3 0.01"/>
    <geom name="wall_west" class="wall" fromto="-0.3 -0.3 0.01 -0.3  0.3 0.01"/>
    <geom name="shoulder_post" type="cylinder" size="0.011" fromto="0 0 0 0 0 0.02" conaffinity="0"
          material="rail"/>

    <body name="upper_arm" pos="0 0 0.01">
      <joint name="shoulder"/>
      <geom name="upper_arm" class="arm" fromto="0 0 0 0.1 0 0"/>
      <body name="forearm" pos="0.1 0 0">
        <joint name="elbow" range="-3 3"/>
        <geom name="forearm" class="arm" fromto="0 0 0 0.1 0 0"/>
        <body name="fingertip" pos="0.11 0 0">
          <geom name="fingertip" type="sphere" size="0.01" material="tip"/>
          <site name="fingertip"/>
        </body>
      </body>
    </body>

    <body name="target" pos="0.1 -0.1 0.01" childclass="target">
      <joint name="target_x" axis="1 0 0" ref="0.1"/>
      <joint name="target_y" axis="0 1 0" ref="-0.1"/>
      <geom name="target" type="sphere" size="0.009" conaffinity="0" material="body"/>
      <site name="target"/>
    </body>
  </worldbody>

  <actuator>
    <motor name="shoulder" joint="shoulder" gear="200" ctrlrange="-1 1"/>
    <motor name="elbow" joint="elbow" gear="200" ctrlrange="-1 1"/>
  </actuator>
</mujoco>
