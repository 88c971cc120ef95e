<!-- Hopper, the paper's variant: the model pybullet-gym's HopperMuJoCoEnv-v0 simulated on PyBullet, on MuJoCo.

     Every number below is what PyBullet itself made of pybullet-gym's hopper (measured with getDynamicsInfo and
     getJointInfo on PyBullet 3.2.7; the measurements and their sources are in tasks/hopper_paper.py):
     - masses are PyBullet's density 1000 times the capsule volumes, centres of mass at the capsules' middles, and
       inertias PyBullet's box approximation (the axis-aligned bounding box of each link's capsule, widened by
       Bullet's 0.04 collision margin), written out here as explicit inertials;
     - no joint damping, armature or stiffness (PyBullet's MJCF loader reads none of them);
     - hinge ranges as PyBullet read them, enforced by PyBullet as hard limits (stiff limits here);
     - 0.0165 s control period as 4 steps of 0.0165/4, gravity 9.8, semi-implicit Euler as Bullet's.
     Frames. PyBullet's hopper has its torso frame, and so the pitch hinge rooty, at the world origin, 1.25 below
     the torso's middle (pybullet-gym's file gives the root joints pos="0 0 0" in global coordinates). So the
     torso body sits at the origin here with its capsule 1.05-1.45 above it: rootz reads 0 with the hopper where
     it was loaded (PyBullet ignores MJCF's `ref`, so there is none here) and rootx, rootz are the position of that
     point under the torso. Each other body's frame is at its hinge. Written in local coordinates, the way both
     engines read them alike: PyBullet loads this file as it loaded pybullet-gym's (tests/test_tasks_paper_locomotion.py).
     Contacts. Every contact of the paper's hopper was robot against floor: pybullet-gym loads with
     URDF_USE_SELF_COLLISION_EXCLUDE_ALL_PARENTS and the hopper is one chain, so no two links ever touched. Bullet
     multiplies frictions (0.8 of the links times 0.8 of the floor), so each geom here carries the product 0.64, which
     MuJoCo's max rule keeps; no rolling friction and no restitution (the links' restitution is 0). The robot's
     geoms have contype 1 and conaffinity 0, the floor 1 and 1: both engines apply the same OR rule to them, so the
     robot touches the floor only, the contacts pybullet-gym's flag left (its file has 1/1 on the links). Contacts and limits are stiff for Bullet's hard ones: limits at solref of 2 timesteps, damping
     ratio 1.2, which reproduces Bullet's limit recovery; contacts as written here are that law critically damped,
     the task's `contacts="stiff"`, and the task's default `contacts="erp"` replaces it when loaded with the law
     that throws a foot reset inside the floor out as Bullet's contact ERP 0.9 does (tasks/walker_paper.py).
-->
<mujoco model="hopper_paper">
  <include file="common.xml"/>
  <compiler angle="degree" inertiafromgeom="false"/>
  <option timestep="0.004125" gravity="0 0 -9.8" integrator="Euler"/>

  <default>
    <joint solreflimit="0.00825 1.2" solimplimit="0.99 0.999 0.001"/>
    <geom solref="0.00825 1" solimp="0.99 0.999 0.001" material="body"/>
  </default>

  <worldbody>
    <geom name="floor" type="plane" size="40 40 0.1" contype="1" conaffinity="1" condim="3" friction="0.64 0 0"
          material="grid"/>

    <body name="torso" pos="0 0 0">
      <inertial pos="0 0 1.25" mass="3.665192295235619"
                diaginertia="0.11264361102090639 0.11264361102090639 0.019792038721966075"/>
      <joint name="rootx" type="slide" axis="1 0 0" pos="0 0 0" limited="false"/>
      <joint name="rootz" type="slide" axis="0 0 1" pos="0 0 0" limited="false"/>
      <joint name="rooty" type="hinge" axis="0 1 0" pos="0 0 0" limited="false"/>
      <geom name="torso" type="capsule" fromto="0 0 1.05 0 0 1.45" size="0.05" contype="1" conaffinity="0"
            condim="3" friction="0.64 0 0"/>

      <body name="thigh" pos="0 0 1.05">
        <inertial pos="0 0 -0.225" mass="4.057890077863049"
                  diaginertia="0.14517098787635424 0.14517098787635424 0.021912606783264114"/>
        <joint name="thigh" type="hinge" axis="0 -1 0" pos="0 0 0" limited="true" range="-150 0"/>
        <geom name="thigh" type="capsule" fromto="0 0 0 0 0 -0.45" size="0.05" contype="1" conaffinity="0"
              condim="3" friction="0.64 0 0"/>

        <body name="leg" pos="0 0 -0.45">
          <inertial pos="0 0 -0.25" mass="2.781356678001823"
                    diaginertia="0.10689681448332983 0.10689681448332983 0.011867121560890273"/>
          <joint name="leg" type="hinge" axis="0 -1 0" pos="0 0 0" limited="true" range="-150 0"/>
          <geom name="leg" type="capsule" fromto="0 0 0 0 0 -0.5" size="0.04" contype="1" conaffinity="0"
                condim="3" friction="0.64 0 0"/>

          <body name="foot" pos="0 0 -0.5">
            <inertial pos="0.065 0 0" mass="5.3155743502388155"
                      diaginertia="0.03543716138442669 0.17191452442281518 0.17191452442281518"/>
            <joint name="foot" type="hinge" axis="0 -1 0" pos="0 0 0" limited="true" range="-45 45"/>
            <geom name="foot" type="capsule" fromto="-0.13 0 0 0.26 0 0" size="0.06" contype="1" conaffinity="0"
                  condim="3" friction="0.64 0 0"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <!-- pybullet-gym's torque: power 0.75 × power_coef 100 × clip(a, -1, 1) = 75 N·m per unit of action. -->
  <actuator>
    <motor name="thigh" joint="thigh" gear="75" ctrllimited="true" ctrlrange="-1 1"/>
    <motor name="leg" joint="leg" gear="75" ctrllimited="true" ctrlrange="-1 1"/>
    <motor name="foot" joint="foot" gear="75" ctrllimited="true" ctrlrange="-1 1"/>
  </actuator>
</mujoco>
