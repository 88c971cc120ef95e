<!-- Half cheetah, the paper's variant: the model pybullet-gym's HalfCheetahMuJoCoEnv-v0 simulated on PyBullet,
     on MuJoCo.

     Every number below is what PyBullet itself made of pybullet-gym's half cheetah (measured with getDynamicsInfo
     and getJointInfo on PyBullet 3.2.7; the measurements and their sources are in tasks/half_cheetah_paper.py):
     - PyBullet ignores settotalmass: each link weighs density 1000 times its capsules' volume, except the two feet,
       which pybullet-gym's file gives <inertial mass="10"/> (38.19 kg in all, not 14);
     - every centre of mass is at its body's origin (the joint): PyBullet moves the inertial frame only for fromto
       capsules, and the legs' capsules are placed by pos;
     - inertias are PyBullet's box approximation (each link's bounding box, widened by Bullet's 0.04 margin);
     - no joint damping, armature or stiffness (PyBullet's MJCF loader reads none of them: the legs are not springs);
     - joint ranges as PyBullet read them from pybullet-gym's file (fthigh -1.5..0.8, fshin -1.2..1.1,
       ffoot -3.1..-0.3: the front foot starts outside its range), hard limits in PyBullet, stiff ones here;
     - 0.0165 s control period as 4 steps of 0.0165/4, gravity 9.8, semi-implicit Euler as Bullet's.
     Frames as in pybullet-gym's file (local coordinates, each hinge at its body's origin), so PyBullet loads this
     file as it loaded pybullet-gym's (tests/test_tasks_paper_locomotion.py). rootx and rootz read 0 at the start.
     Contacts. The robot's geoms never touch one another (contype 1, conaffinity 0, as pybullet-gym's); against the
     floor Bullet multiplies the frictions, 0.8 of the links times 0.8 of the floor, so each geom here carries the
     product 0.64 (MuJoCo keeps the larger of the pair). Rolling and spinning friction 0.08 = 0.1 of the floor times
     0.8 of the links (Bullet's r0·f1 + r1·f0), which the floor had from the second episode on; no restitution (the
     links' is 0). Contacts and limits are stiff for Bullet's hard ones: limits at solref of 2 timesteps, damping
     ratio 1.2, which reproduces Bullet's limit recovery; contacts as written here are that law critically damped,
     the task's `contacts="stiff"`, and the task's default `contacts="erp"` replaces it when loaded with the law
     that throws a foot reset inside the floor out as Bullet's contact ERP 0.9 does (tasks/walker_paper.py).
-->
<mujoco model="half_cheetah_paper">
  <include file="common.xml"/>
  <compiler angle="radian" inertiafromgeom="false"/>
  <option timestep="0.004125" gravity="0 0 -9.8" integrator="Euler"/>

  <default>
    <joint solreflimit="0.00825 1.2" solimplimit="0.99 0.999 0.001"/>
    <geom solref="0.00825 1" solimp="0.99 0.999 0.001" material="body"/>
    <default class="lower_leg">
      <geom material="pole"/>
    </default>
  </default>

  <worldbody>
    <geom name="floor" type="plane" size="40 40 40" contype="1" conaffinity="1" condim="6"
          friction="0.64 0.08 0.08" material="grid"/>

    <body name="torso" pos="0 0 0.7">
      <inertial pos="0 0 0" mass="9.45733335583469"
                diaginertia="0.11850954790425451 1.5646349198758465 1.4927563304017173"/>
      <joint name="rootx" type="slide" axis="1 0 0" pos="0 0 0" limited="false"/>
      <joint name="rootz" type="slide" axis="0 0 1" pos="0 0 0" limited="false"/>
      <joint name="rooty" type="hinge" axis="0 1 0" pos="0 0 0" limited="false"/>
      <geom name="torso" type="capsule" fromto="-0.5 0 0 0.5 0 0" size="0.046" contype="1" conaffinity="0"
            condim="6" friction="0.64 0.08 0.08"/>
      <geom name="head" type="capsule" pos="0.6 0 0.1" axisangle="0 1 0 0.87" size="0.046 0.15" contype="1"
            conaffinity="0" condim="6" friction="0.64 0.08 0.08"/>

      <body name="bthigh" pos="-0.5 0 0">
        <inertial pos="0 0 0" mass="2.3355269537212036"
                  diaginertia="0.026652967211981606 0.043289211762144474 0.019930894585686074"/>
        <joint name="bthigh" type="hinge" axis="0 1 0" pos="0 0 0" limited="true" range="-0.52 1.05"/>
        <geom name="bthigh" type="capsule" pos="0.1 0 -0.13" axisangle="0 1 0 -3.8" size="0.046 0.145"
              contype="1" conaffinity="0" condim="6" friction="0.64 0.08 0.08"/>
        <body name="bshin" pos="0.16 0 -0.25">
          <inertial pos="0 0 0" mass="2.4020031892472424"
                    diaginertia="0.014834623910841841 0.043925331488187634 0.032479133422815595"/>
          <joint name="bshin" type="hinge" axis="0 1 0" pos="0 0 0" limited="true" range="-0.785 0.785"/>
          <geom name="bshin" class="lower_leg" type="capsule" pos="-0.14 0 -0.07" axisangle="0 1 0 -2.03"
                size="0.046 0.15" contype="1" conaffinity="0" condim="6" friction="0.64 0.08 0.08"/>
          <body name="bfoot" pos="-0.28 0 -0.14">
            <inertial pos="0 0 0" mass="10"
                      diaginertia="0.07927708076065788 0.09446023602144789 0.029289821982292942"/>
            <joint name="bfoot" type="hinge" axis="0 1 0" pos="0 0 0" limited="true" range="-0.4 0.785"/>
            <geom name="bfoot" class="lower_leg" type="capsule" pos="0.03 0 -0.097" axisangle="0 1 0 -0.27"
                  size="0.046 0.094" contype="1" conaffinity="0" condim="6" friction="0.64 0.08 0.08"/>
          </body>
        </body>
      </body>

      <body name="fthigh" pos="0.5 0 0">
        <inertial pos="0 0 0" mass="2.1759843846871485"
                  diaginertia="0.024566760558901394 0.035076196006900914 0.013579024098597145"/>
        <joint name="fthigh" type="hinge" axis="0 1 0" pos="0 0 0" limited="true" range="-1.5 0.8"/>
        <geom name="fthigh" type="capsule" pos="-0.07 0 -0.12" axisangle="0 1 0 0.52" size="0.046 0.133"
              contype="1" conaffinity="0" condim="6" friction="0.64 0.08 0.08"/>
        <body name="fshin" pos="-0.14 0 -0.24">
          <inertial pos="0 0 0" mass="1.8170134062463057"
                    diaginertia="0.015169275220180781 0.023169122181025216 0.010563047215886386"/>
          <joint name="fshin" type="hinge" axis="0 1 0" pos="0 0 0" limited="true" range="-1.2 1.1"/>
          <geom name="fshin" class="lower_leg" type="capsule" pos="0.065 0 -0.09" axisangle="0 1 0 -0.6"
                size="0.046 0.106" contype="1" conaffinity="0" condim="6" friction="0.64 0.08 0.08"/>
          <body name="ffoot" pos="0.13 0 -0.18">
            <inertial pos="0 0 0" mass="10"
                      diaginertia="0.05643309656387259 0.08506240486834088 0.04273597502597122"/>
            <joint name="ffoot" type="hinge" axis="0 1 0" pos="0 0 0" limited="true" range="-3.1 -0.3"/>
            <geom name="ffoot" class="lower_leg" type="capsule" pos="0.045 0 -0.07" axisangle="0 1 0 -0.6"
                  size="0.046 0.07" contype="1" conaffinity="0" condim="6" friction="0.64 0.08 0.08"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <!-- pybullet-gym's torque: power 1 × the power_coef set in HalfCheetah.robot_specific_reset × clip(a, -1, 1). -->
  <actuator>
    <motor name="bthigh" joint="bthigh" gear="120" ctrllimited="true" ctrlrange="-1 1"/>
    <motor name="bshin" joint="bshin" gear="90" ctrllimited="true" ctrlrange="-1 1"/>
    <motor name="bfoot" joint="bfoot" gear="60" ctrllimited="true" ctrlrange="-1 1"/>
    <motor name="fthigh" joint="fthigh" gear="140" ctrllimited="true" ctrlrange="-1 1"/>
    <motor name="fshin" joint="fshin" gear="60" ctrllimited="true" ctrlrange="-1 1"/>
    <motor name="ffoot" joint="ffoot" gear="30" ctrllimited="true" ctrlrange="-1 1"/>
  </actuator>
</mujoco>
