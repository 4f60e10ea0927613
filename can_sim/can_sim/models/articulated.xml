<!--
  Planar articulated robot of the CAN simulator, seen from above (no gravity): a base that slides
  along x (joint base_slide, range [-1, 1] m) carries a serial arm of four hinges joint_1 ..
  joint_4 about z. At zero angles every link points along +y. Each link is a capsule of length
  0.25 m and radius 0.025 m; the end effector is the site "tip" at the end of link_4 (reach 1 m
  from joint_1). The base is a capsule along x (half-length 0.06 m, radius 0.05 m).
  can_sim.robots reads these dimensions back through named accessors for its kinematics.
  Units: m, kg, s, rad, N, N*m.
-->
<mujoco model="articulated">
  <compiler angle="radian"/>
  <!-- Euler integrates joint damping implicitly (eulerdamp); the control period is 4 steps. -->
  <option timestep="0.005" gravity="0 0 0" integrator="Euler">
    <flag warmstart="disable"/>
  </option>

  <visual>
    <global offwidth="640" offheight="640"/>
  </visual>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1=".92 .92 .92" rgb2=".85 .85 .85"
             width="200" height="200"/>
    <material name="grid" texture="grid" texrepeat="6 3"/>
    <material name="self" rgba=".2 .4 .8 1"/>
    <material name="base" rgba=".3 .3 .3 1"/>
  </asset>

  <default>
    <joint type="hinge" axis="0 0 1" limited="true" range="-2.5 2.5" armature="0.01"/>
    <!-- Only the robot (contype 1) and the door walls (conaffinity 1) collide; no self-collision. -->
    <geom contype="1" conaffinity="0" condim="1" type="capsule" size="0.025" mass="0.1"
          material="self"/>
  </default>

  <worldbody>
    <light name="top" pos="0 0.5 3" dir="0 0 -1" directional="true"/>
    <camera name="top" pos="0 0.5 4.2" xyaxes="1 0 0 0 1 0" fovy="45"/>
    <geom name="floor" type="plane" pos="0 0.5 -0.06" size="1.7 0.9 0.1" material="grid"
          contype="0"/>
    <geom name="rail" type="box" pos="0 0 -0.055" size="1.1 0.01 0.004" rgba=".5 .5 .5 1"
          contype="0" mass="0"/>
    <body name="base" pos="0 0 0">
      <joint name="base_slide" type="slide" axis="1 0 0" range="-1 1" damping="2"
             armature="0"/>
      <geom name="base" fromto="-0.06 0 0 0.06 0 0" size="0.05" mass="0.5" material="base"/>
      <body name="link_1" pos="0 0 0">
        <joint name="joint_1" range="-1.5 1.5" damping="0.5"/>
        <geom name="link_1" fromto="0 0 0 0 0.25 0"/>
        <body name="link_2" pos="0 0.25 0">
          <joint name="joint_2" damping="0.3"/>
          <geom name="link_2" fromto="0 0 0 0 0.25 0"/>
          <body name="link_3" pos="0 0.25 0">
            <joint name="joint_3" damping="0.15"/>
            <geom name="link_3" fromto="0 0 0 0 0.25 0"/>
            <body name="link_4" pos="0 0.25 0">
              <joint name="joint_4" damping="0.08"/>
              <geom name="link_4" fromto="0 0 0 0 0.25 0"/>
              <site name="tip" pos="0 0.25 0" size="0.02" rgba="1 .5 0 1"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor name="joint_1" joint="joint_1" ctrllimited="true" ctrlrange="-1 1"/>
    <motor name="joint_2" joint="joint_2" ctrllimited="true" ctrlrange="-0.6 0.6"/>
    <motor name="joint_3" joint="joint_3" ctrllimited="true" ctrlrange="-0.3 0.3"/>
    <motor name="joint_4" joint="joint_4" ctrllimited="true" ctrlrange="-0.15 0.15"/>
    <motor name="base_slide" joint="base_slide" ctrllimited="true" ctrlrange="-1.5 1.5"/>
  </actuator>
</mujoco>
