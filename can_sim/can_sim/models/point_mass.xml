<!--
  Point mass of the CAN simulator: a 0.5 kg sphere (radius 0.05 m) moving in the horizontal
  x-y plane on two slide joints, driven by two force motors. Top-down world: no gravity.
  The arena is the square [-1, 1] m x [-1, 1] m, enforced by the joint ranges (the centre of the
  mass stays inside it). Attribute bodies (target, obstacles, door walls) are added by
  can_sim.robots at load time through MjSpec.
  Units: m, kg, s, N.
-->
<mujoco model="point_mass">
  <compiler angle="radian"/>
  <!-- One physics step per 0.02 s control step (EnvConfig.timestep overrides this). Euler
       integrates the joint damping implicitly (eulerdamp), so the 1 s velocity time constant is
       integrated stably; contacts and joint limits use solref time constant 0.04 s = 2 steps,
       MuJoCo's stability floor (it would raise a shorter one to this anyway). -->
  <option timestep="0.02" gravity="0 0 0" integrator="Euler">
    <flag warmstart="disable"/>
  </option>

  <visual>
    <global offwidth="640" offheight="640"/>
  </visual>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1=".92 .92 .92" rgb2=".85 .85 .85"
             width="200" height="200"/>
    <material name="grid" texture="grid" texrepeat="4 4"/>
    <material name="self" rgba=".2 .4 .8 1"/>
  </asset>

  <default>
    <joint type="slide" damping="0.5" limited="true" range="-1 1" solreflimit="0.04 1"/>
    <!-- Only the robot (contype 1) and the door walls (conaffinity 1) collide. -->
    <geom contype="0" conaffinity="0" condim="1" solref="0.04 1"/>
    <motor ctrllimited="true" ctrlrange="-1 1"/>
  </default>

  <worldbody>
    <light name="top" pos="0 0 3" dir="0 0 -1" directional="true"/>
    <camera name="top" pos="0 0 3.2" xyaxes="1 0 0 0 1 0" fovy="45"/>
    <geom name="floor" type="plane" pos="0 0 -0.06" size="1.1 1.1 0.1" material="grid"/>
    <body name="pointmass" pos="0 0 0">
      <joint name="root_x" axis="1 0 0"/>
      <joint name="root_y" axis="0 1 0"/>
      <geom name="pointmass" type="sphere" size="0.05" mass="0.5" contype="1"
            material="self"/>
    </body>
  </worldbody>

  <actuator>
    <motor name="root_x" joint="root_x"/>
    <motor name="root_y" joint="root_y"/>
  </actuator>
</mujoco>
