<!-- Point mass: a 1 kg ball sliding on a plane, pushed by two motors along x and y, slowed by viscous damping.

     Nothing collides and there is no gravity along the plane, so the dynamics are linear,
         m ẍ = u_x − c ẋ,   m ÿ = u_y − c ẏ   (m = 1 kg, c = 0.5 N·s/m),
     and one control step (5 Euler steps of 0.02 s, damping integrated implicitly) is a linear map of
     (x, y, ẋ, ẏ, u): exactly what the ridge model in ridge.py can learn. -->
<mujoco model="point_mass">
  <option timestep="0.02" integrator="Euler" gravity="0 0 0"/>

  <worldbody>
    <light name="light" pos="0 0 3"/>
    <geom name="floor" type="plane" size="2 2 .1" rgba=".8 .8 .8 1" contype="0" conaffinity="0"/>
    <site name="target" pos="0 0 0.01" size="0.03" rgba="1 .3 .3 1"/>
    <body name="mass" pos="0 0 0.05">
      <joint name="x" type="slide" axis="1 0 0" damping="0.5"/>
      <joint name="y" type="slide" axis="0 1 0" damping="0.5"/>
      <geom name="mass" type="sphere" size="0.05" mass="1" rgba=".2 .4 .9 1" contype="0" conaffinity="0"/>
    </body>
  </worldbody>

  <actuator>
    <motor name="x" joint="x" gear="1" ctrllimited="true" ctrlrange="-1 1"/>
    <motor name="y" joint="y" gear="1" ctrllimited="true" ctrlrange="-1 1"/>
  </actuator>
</mujoco>
