<!-- Tabletop: an upper-body puppet (9 x Feetech STS3215) on a plinth: torso yaw, head pan/tilt, and per arm
     shoulder pitch, shoulder roll, elbow (OP3-style axes). Link frames world-aligned at q = 0 (arms out).
     Figure geoms (plinth included): contype 1 / conaffinity 1; floor 2 / 2 (never checked against the figure). -->
<mujoco model="tabletop">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002"/>
  <visual>
    <global offwidth="640" offheight="480"/>
  </visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.32 0.34 0.36" rgb2="0.26 0.28 0.30" width="256" height="256"/>
    <material name="floor" texture="grid" texrepeat="8 8"/>
    <material name="shell" rgba="0.9 0.75 0.55 1"/>
    <material name="servo" rgba="0.12 0.12 0.14 1"/>
    <material name="plinth" rgba="0.35 0.25 0.18 1"/>
  </asset>
  <default>
    <joint damping="0.6" armature="0.028" frictionloss="0.05"/>
    <geom contype="1" conaffinity="1" material="shell" density="500"/>
    <position kp="30" forcerange="-2.9 2.9" inheritrange="1"/>
    <default class="servo">
      <geom type="box" material="servo"/>
    </default>
  </default>
  <worldbody>
    <light pos="0.5 -0.5 1.0" dir="-0.5 0.5 -1" directional="true"/>
    <geom name="floor" type="plane" size="1 1 0.05" material="floor" contype="2" conaffinity="2"/>
    <body name="base">
      <geom name="plinth" type="box" pos="0 0 0.05" size="0.06 0.05 0.05" material="plinth"/>
      <body name="torso" pos="0 0 0.1">
        <joint name="torso_yaw" axis="0 0 1" range="-1.2 1.2"/>
        <geom name="waist" class="servo" pos="0 0 0.012" size="0.02 0.025 0.012"/>
        <geom name="chest" type="box" pos="0 0 0.09" size="0.04 0.06 0.06"/>
        <body name="head_pan_link" pos="0 0 0.158">
          <joint name="head_pan" axis="0 0 1" range="-1.4 1.4"/>
          <geom name="neck" class="servo" pos="0 0 0.012" size="0.012 0.016 0.012"/>
          <body name="head_tilt_link" pos="0 0 0.026">
            <joint name="head_tilt" axis="0 -1 0" range="-0.7 0.5"/>
            <geom name="head" type="sphere" pos="0.005 0 0.045" size="0.04"/>
            <geom name="nose" type="sphere" pos="0.045 0 0.04" size="0.008"/>
          </body>
        </body>
        <body name="l_sho_pitch_link" pos="0 0.072 0.13">
          <joint name="l_sho_pitch" axis="0 1 0" range="-3.0 3.0"/>
          <geom name="l_sho_servo" class="servo" pos="0 0.01 0" size="0.012 0.008 0.014"/>
          <body name="l_sho_roll_link" pos="0 0.022 0">
            <joint name="l_sho_roll" axis="-1 0 0" range="-1.5 1.65"/>
            <geom name="l_upper_arm" type="capsule" fromto="0 0.012 0 0 0.072 0" size="0.016"/>
            <body name="l_el_link" pos="0 0.09 0">
              <joint name="l_el" axis="1 0 0" range="-0.2 2.2"/>
              <geom name="l_forearm" type="capsule" fromto="0 0.012 0 0 0.076 0" size="0.014"/>
              <geom name="l_hand" type="sphere" pos="0 0.095 0" size="0.017"/>
            </body>
          </body>
        </body>
        <body name="r_sho_pitch_link" pos="0 -0.072 0.13">
          <joint name="r_sho_pitch" axis="0 -1 0" range="-3.0 3.0"/>
          <geom name="r_sho_servo" class="servo" pos="0 -0.01 0" size="0.012 0.008 0.014"/>
          <body name="r_sho_roll_link" pos="0 -0.022 0">
            <joint name="r_sho_roll" axis="-1 0 0" range="-1.65 1.5"/>
            <geom name="r_upper_arm" type="capsule" fromto="0 -0.012 0 0 -0.072 0" size="0.016"/>
            <body name="r_el_link" pos="0 -0.09 0">
              <joint name="r_el" axis="1 0 0" range="-2.2 0.2"/>
              <geom name="r_forearm" type="capsule" fromto="0 -0.012 0 0 -0.076 0" size="0.014"/>
              <geom name="r_hand" type="sphere" pos="0 -0.095 0" size="0.017"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <contact>
    <!-- base is welded to the world, which disables the parent-child filter for its child. -->
    <exclude body1="base" body2="torso"/>
    <exclude body1="torso" body2="head_tilt_link"/>
  </contact>
  <actuator>
    <position name="torso_yaw_act" joint="torso_yaw"/>
    <position name="head_pan_act" joint="head_pan"/>
    <position name="head_tilt_act" joint="head_tilt"/>
    <position name="l_sho_pitch_act" joint="l_sho_pitch"/>
    <position name="l_sho_roll_act" joint="l_sho_roll"/>
    <position name="l_el_act" joint="l_el"/>
    <position name="r_sho_pitch_act" joint="r_sho_pitch"/>
    <position name="r_sho_roll_act" joint="r_sho_roll"/>
    <position name="r_el_act" joint="r_el"/>
  </actuator>
</mujoco>
