<!-- Inverted pendulum (cart-pole): gymnasium's InvertedPendulum-v5 model, rewritten.

     The physical facts are InvertedPendulum-v5's: RK4 at 0.02 s (two steps per control step, in
     inverted_pendulum.py), gravity 9.81, every joint damped by 1 and limited, the cart a capsule of radius 0.1 and
     half-length 0.1 sliding on [−1, 1] m, the pole a capsule of radius 0.049 from the hinge to (0.001, 0, 0.6)
     turning within ±90°, masses and inertias from the geoms at MuJoCo's default density 1000, and a motor of
     gear 100 with ctrlrange [−3, 3] on the slider. No geom collides (contype 0), so friction never acts. The
     capsule orientation is written as the reference writes it (quat 0.707 0 0.707 0, normalised by MuJoCo) so
     that the compiled inertias match to the last bit. -->
<mujoco model="inverted_pendulum">
  <include file="common.xml"/>
  <compiler angle="degree" inertiafromgeom="true"/>
  <option timestep="0.02" integrator="RK4" gravity="0 0 -9.81"/>

  <default>
    <joint damping="1" armature="0" limited="true"/>
    <geom contype="0" friction="1 0.1 0.1" material="body"/>
  </default>

  <worldbody>
    <light name="light" pos="0 0 3"/>
    <geom name="rail" type="capsule" pos="0 0 0" quat="0.707 0 0.707 0" size="0.02 1" material="rail"/>
    <body name="cart" pos="0 0 0">
      <joint name="slider" type="slide" axis="1 0 0" pos="0 0 0" range="-1 1"/>
      <geom name="cart" type="capsule" pos="0 0 0" quat="0.707 0 0.707 0" size="0.1 0.1"/>
      <body name="pole" pos="0 0 0">
        <joint name="hinge" type="hinge" axis="0 1 0" pos="0 0 0" range="-90 90"/>
        <geom name="pole" type="capsule" fromto="0 0 0 0.001 0 0.6" size="0.049" material="pole"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor name="slide" joint="slider" gear="100" ctrllimited="true" ctrlrange="-3 3"/>
  </actuator>
</mujoco>
