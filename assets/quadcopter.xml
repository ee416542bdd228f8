<!--
  quadsim quadcopter template (plus configuration, paper eq 8).

  This file holds the structure, names and looks of the model only. Every physical value (mass, inertia, arm
  length, rotor gears and limits, drag coefficients, gravity, hover keyframe) is written into it by
  quadsim.model.build_spec() from quadsim.params.QuadParams, the single source of truth; the zeros below are
  placeholders that the builder always overwrites. Compile it through quadsim.model.build_model(), or write a
  filled copy with `quadsim model --out quad.xml` to open it in the MuJoCo viewer.

  Frames: world z up, gravity -z. Body x towards rotor 1, y towards rotor 4, z along the thrust.
  Actuator groups: 0 = rotor thrusts (ctrl in N), 1 = aerodynamic drag (affine velocity bias, no ctrl),
  so model.opt.disableactuator = 1 << 1 switches drag off.
-->
<mujoco model="quadcopter">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="RK4" gravity="0 0 0"/>

  <visual>
    <global offwidth="640" offheight="480"/>
    <headlight ambient="0.4 0.4 0.4" diffuse="0.6 0.6 0.6"/>
  </visual>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.2 0.3 0.4" rgb2="0.3 0.4 0.5" width="256" height="256"/>
    <material name="grid" texture="grid" texrepeat="8 8" reflectance="0.1"/>
    <material name="frame" rgba="0.15 0.15 0.15 1"/>
    <material name="prop_ccw" rgba="0.85 0.3 0.2 0.6"/>
    <material name="prop_cw" rgba="0.2 0.4 0.85 0.6"/>
  </asset>

  <default>
    <default class="visual">
      <geom contype="0" conaffinity="0" group="1" mass="0"/>
    </default>
  </default>

  <worldbody>
    <light name="sun" pos="0 0 10" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="0 0 0.05" material="grid"/>
    <camera name="overview" pos="2.5 -2.5 2.5" xyaxes="1 1 0 -0.4 0.4 1" mode="fixed"/>

    <body name="quad" pos="0 0 1">
      <freejoint name="root"/>
      <inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/>
      <camera name="chase" pos="-1.2 0 0.5" xyaxes="0 -1 0 0.4 0 1" mode="trackcom"/>
      <geom name="hull" type="box" size="0.05 0.05 0.02" material="frame" mass="0"/>
      <geom name="arm_x" class="visual" type="capsule" size="0.008" fromto="0 0 0 0 0 0" material="frame"/>
      <geom name="arm_y" class="visual" type="capsule" size="0.008" fromto="0 0 0 0 0 0" material="frame"/>
      <geom name="prop1" class="visual" type="cylinder" size="0.1 0.004" material="prop_ccw"/>
      <geom name="prop2" class="visual" type="cylinder" size="0.1 0.004" material="prop_cw"/>
      <geom name="prop3" class="visual" type="cylinder" size="0.1 0.004" material="prop_ccw"/>
      <geom name="prop4" class="visual" type="cylinder" size="0.1 0.004" material="prop_cw"/>
      <site name="imu" pos="0 0 0" size="0.01" rgba="0 1 0 1"/>
      <site name="rotor1" size="0.01"/>
      <site name="rotor2" size="0.01"/>
      <site name="rotor3" size="0.01"/>
      <site name="rotor4" size="0.01"/>
      <!-- Carries the rotors' net angular momentum I_r * Omega_Gamma about body z (eq 12); see quadsim.model. -->
      <body name="flywheel" pos="0 0 0">
        <joint name="flywheel" type="hinge" axis="0 0 1"/>
        <inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <general name="rotor1" site="rotor1" group="0"/>
    <general name="rotor2" site="rotor2" group="0"/>
    <general name="rotor3" site="rotor3" group="0"/>
    <general name="rotor4" site="rotor4" group="0"/>
    <!-- Drag as affine velocity-bias actuators on the free joint. A free joint's first three dofs are the world-frame
         linear velocity, its last three the body-frame angular velocity, so a joint transmission gives exactly the
         frames of the equations without a site Jacobian per actuator.
         Translational drag -A zeta_dot, world frame, eq (24)-(25). -->
    <general name="drag_x" joint="root" gear="1 0 0 0 0 0" group="1" gainprm="0" biastype="affine"/>
    <general name="drag_y" joint="root" gear="0 1 0 0 0 0" group="1" gainprm="0" biastype="affine"/>
    <general name="drag_z" joint="root" gear="0 0 1 0 0 0" group="1" gainprm="0" biastype="affine"/>
    <!-- Rotational drag -Ar omega, body frame, NOTES erratum 2. -->
    <general name="drag_p" joint="root" gear="0 0 0 1 0 0" group="1" gainprm="0" biastype="affine"/>
    <general name="drag_q" joint="root" gear="0 0 0 0 1 0" group="1" gainprm="0" biastype="affine"/>
    <general name="drag_r" joint="root" gear="0 0 0 0 0 1" group="1" gainprm="0" biastype="affine"/>
  </actuator>

  <sensor>
    <gyro name="gyro" site="imu"/>
    <accelerometer name="accelerometer" site="imu"/>
    <framequat name="orientation" objtype="site" objname="imu"/>
    <framepos name="position" objtype="site" objname="imu"/>
    <velocimeter name="velocimeter" site="imu"/>
  </sensor>

  <keyframe>
    <key name="hover"/>
  </keyframe>
</mujoco>
