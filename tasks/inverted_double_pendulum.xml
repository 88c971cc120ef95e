<!-- Inverted double pendulum on a cart: gymnasium's InvertedDoublePendulum-v5 model, rewritten.

     The physical facts are InvertedDoublePendulum-v5's: RK4 at 0.01 s (five steps per control step, in
     inverted_double_pendulum.py), gravity (1e-5, 0, −9.81) (the reference's tiny sideways component is kept, it
     is part of its dynamics), every joint damped by 0.05, the cart a capsule of radius 0.1 and half-length 0.1
     sliding on [−1, 1] m with a limit margin of 0.01, two poles, each a capsule of radius 0.045 and length 0.6,
     on unlimited hinges, masses and inertias from the geoms at density 1000, and a motor of gear 500 with
     ctrlrange [−1, 1] on the slider. No geom collides (contype 0).

     The sensor `slider_limit` reports the slider's joint-limit force, the only constraint acting on the cart's
     degree of freedom (no contacts, no equality constraints); inverted_double_pendulum.py turns it into the
     observation's constraint force. -->
<mujoco model="inverted_double_pendulum">
  <include file="common.xml"/>
  <compiler angle="degree" inertiafromgeom="true"/>
  <option timestep="0.01" integrator="RK4" gravity="1e-5 0 -9.81"/>

  <default>
    <joint damping="0.05"/>
    <geom contype="0" friction="1 0.1 0.1" material="body"/>
  </default>

  <worldbody>
    <light name="light" pos="0 0 3"/>
    <geom name="floor" type="plane" pos="0 0 -3" size="40 40 40" material="grid"/>
    <geom name="rail" type="capsule" pos="0 0 0" quat="0.707 0 0.707 0" size="0.02 1" material="rail"/>
    <body name="cart" pos="0 0 0">
      <joint name="slider" type="slide" axis="1 0 0" pos="0 0 0" limited="true" range="-1 1" margin="0.01"/>
      <geom name="cart" type="capsule" pos="0 0 0" quat="0.707 0 0.707 0" size="0.1 0.1"/>
      <body name="pole" pos="0 0 0">
        <joint name="hinge" type="hinge" axis="0 1 0" pos="0 0 0" limited="false"/>
        <geom name="pole" type="capsule" fromto="0 0 0 0 0 0.6" size="0.045" material="pole"/>
        <body name="pole2" pos="0 0 0.6">
          <joint name="hinge2" type="hinge" axis="0 1 0" pos="0 0 0" limited="false"/>
          <geom name="pole2" type="capsule" fromto="0 0 0 0 0 0.6" size="0.045" material="pole"/>
          <site name="tip" pos="0 0 0.6" size="0.01" material="tip"/>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor name="slide" joint="slider" gear="500" ctrllimited="true" ctrlrange="-1 1"/>
  </actuator>

  <sensor>
    <jointlimitfrc name="slider_limit" joint="slider"/>
  </sensor>
</mujoco>
