<!-- Shared look of the task suite: colours, floor texture, lighting. Included by each task's model; it carries
     no physics, so including it changes no dynamics. -->
<mujoco>
  <visual>
    <headlight ambient=".4 .4 .4" diffuse=".8 .8 .8" specular=".1 .1 .1"/>
    <map znear=".01"/>
  </visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1=".1 .2 .3" rgb2=".2 .3 .4" width="300" height="300"
             mark="edge" markrgb=".2 .3 .4"/>
    <material name="grid" texture="grid" texrepeat="1 1" texuniform="true" reflectance=".2"/>
    <material name="body" rgba=".7 .5 .3 1"/>
    <material name="pole" rgba="0 .7 .7 1"/>
    <material name="rail" rgba=".3 .3 .7 1"/>
    <material name="tip" rgba=".8 .3 .3 1"/>
  </asset>
</mujoco>
