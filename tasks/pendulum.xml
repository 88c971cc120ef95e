<!-- Pendulum: gymnasium's Pendulum-v1 as a MuJoCo model.

     Pendulum-v1 integrates  θ̈ = 3g/(2l)·sin θ + 3/(m l²)·u  with semi-implicit Euler (velocity first, then
     position), g = 10, m = l = 1, dt = 0.05, θ = 0 upright. A uniform rod of mass 1 and length 1 hinged at one end
     has exactly that equation: gravity's torque about the pivot is m g (l/2) sin θ and the inertia about the pivot
     m l²/3. The rod's inertial is written out (mass 1, centre of mass at 0.5, inertia 1/12 about the centre,
     so 1/12 + 1/4 = 1/3 about the pivot) rather than derived from a geom, so the visual geom cannot change it.
     MuJoCo's Euler integrator is the same semi-implicit scheme. The speed clip θ̇ ∈ [−8, 8] is not physics and
     lives in pendulum.py (Pendulum.post_step). -->
<mujoco model="pendulum">
  <include file="common.xml"/>
  <option timestep="0.05" integrator="Euler" gravity="0 0 -10"/>

  <worldbody>
    <light name="light" pos="0 0 3"/>
    <geom name="floor" type="plane" pos="0 0 -1.2" size="2 2 .1" material="grid" contype="0" conaffinity="0"/>
    <!-- The pole points up (+z) at θ = 0; the hinge turns it about +y, so θ > 0 tips it toward +x. -->
    <body name="pole" pos="0 0 0">
      <joint name="hinge" type="hinge" axis="0 1 0" damping="0" armature="0" frictionloss="0" limited="false"/>
      <inertial pos="0 0 0.5" mass="1" diaginertia="0.08333333333333333 0.08333333333333333 1e-6"/>
      <geom name="pole" type="capsule" fromto="0 0 0 0 0 1" size="0.05" material="pole" contype="0" conaffinity="0"/>
      <site name="tip" pos="0 0 1" size="0.06" material="tip"/>
    </body>
  </worldbody>

  <actuator>
    <motor name="torque" joint="hinge" gear="1" ctrllimited="true" ctrlrange="-2 2"/>
  </actuator>
</mujoco>
