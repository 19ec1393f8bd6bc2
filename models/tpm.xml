<!--
  Triple pendulum model (TPM) of SPEC section 2, sagittal plane (x forward, z up).

  Conventions (STYLEGUIDE): every hinge is about axis "0 -1 0", so qpos is the relative
  counter-clockwise angle q = [q_ankle, q_knee, q_hip] and a positive motor torque is
  counter-clockwise on the distal link.  At qpos = 0 every link points along +x, so the
  absolute link elevations are theta1 = q1, theta2 = q1 + q2, theta3 = q1 + q2 + q3.

  Point masses 5 / 5 / 30 kg at the link midpoints (explicit <inertial>; geoms carry no
  mass because inertiafromgeom="false").  No contacts at all: every geom has contype=0 and
  conaffinity=0; the ankle is pinned to the world and the bench checks the virtual foot
  (f_z >= 0, |f_x| <= mu f_z, |tau_ankle| <= d_max f_z) itself.

  Integrator RK4: the pinned, undamped, contact-free pendulum is smooth, so the 4th-order
  method keeps energy and trajectory errors far below the controller's tolerances at
  dt = 1 ms (semi-implicit Euler is 1st order and its only advantage, implicit joint
  damping, is unused with zero damping).  RK4 exists in MuJoCo 2.2.2; implicitfast does not.

  Loads in MuJoCo 2.2.2 (C) and Python mujoco 2.3.7: limits are written with
  limited / ctrllimited explicitly, no autolimits-dependent features.

  sim_bridge.plant scales this text (mass_scale, length_scale) before compiling: keep the
  attribute names it edits (the bodies' pos, the inertials' pos/mass, the link geoms'
  fromto and the sites' pos) in this simple numeric form.
-->
<mujoco model="tpm">
  <compiler angle="radian" inertiafromgeom="false"/>
  <option timestep="0.001" integrator="RK4" gravity="0 0 -9.81"/>

  <visual>
    <global offwidth="960" offheight="720"/>
    <quality shadowsize="2048"/>
  </visual>

  <asset>
    <texture name="grid" type="2d" builtin="checker" width="256" height="256"
             rgb1="0.85 0.85 0.85" rgb2="0.75 0.75 0.75"/>
    <material name="floor" texture="grid" texrepeat="8 8" reflectance="0"/>
  </asset>

  <default>
    <joint type="hinge" axis="0 -1 0" damping="0" armature="0" limited="true"/>
    <geom contype="0" conaffinity="0" group="1"/>
    <motor gear="1" ctrllimited="true" ctrlrange="-250 250"/>
    <site type="sphere" size="0.02" rgba="1 0.3 0.1 1"/>
  </default>

  <worldbody>
    <light name="key" pos="0 -3 3" dir="0 1 -1" directional="true"/>
    <geom name="floor" type="plane" size="3 3 0.05" material="floor" group="0"/>
    <!-- virtual foot outline: +-0.1 m about the ankle, visual only -->
    <geom name="foot" type="box" pos="0 0 0.005" size="0.1 0.05 0.005"
          rgba="0.2 0.2 0.2 1" group="0"/>

    <body name="shank" pos="0 0 0">
      <joint name="ankle" range="0.2 1.8"/>
      <inertial pos="0.25 0 0" mass="5" diaginertia="1e-6 1e-6 1e-6"/>
      <geom name="shank" type="capsule" fromto="0 0 0 0.5 0 0" size="0.025"
            rgba="0.3 0.5 0.8 1"/>
      <site name="shank_com" pos="0.25 0 0"/>

      <body name="thigh" pos="0.5 0 0">
        <joint name="knee" range="0.2 2.6"/>
        <inertial pos="0.25 0 0" mass="5" diaginertia="1e-6 1e-6 1e-6"/>
        <geom name="thigh" type="capsule" fromto="0 0 0 0.5 0 0" size="0.025"
              rgba="0.3 0.6 0.5 1"/>
        <site name="thigh_com" pos="0.25 0 0"/>

        <body name="torso" pos="0.5 0 0">
          <joint name="hip" range="-2.0 0.6"/>
          <inertial pos="0.3 0 0" mass="30" diaginertia="1e-6 1e-6 1e-6"/>
          <geom name="torso" type="capsule" fromto="0 0 0 0.6 0 0" size="0.04"
                rgba="0.8 0.5 0.3 1"/>
          <site name="torso_com" pos="0.3 0 0"/>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor name="ankle" joint="ankle"/>
    <motor name="knee" joint="knee"/>
    <motor name="hip" joint="hip"/>
  </actuator>

  <keyframe>
    <!-- torso vertical, COM (0, 0.9), knee ahead of the ankle (not the mirror posture) -->
    <key name="nominal" qpos="0.938072446795394 1.3836546090503896 -0.7509307290508871"/>
  </keyframe>
</mujoco>
