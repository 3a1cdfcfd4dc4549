<!-- Hexapod: 6 legs x (coxa yaw, femur lift, tibia) = 18 Dynamixel XL430-W250 on a display stand.
     q = 0 stands: coxae straight out, femurs level, tibiae vertical. Femur/tibia axes lie along each leg's
     horizontal normal (positive lifts the femur, swings the foot outwards); link frames world-aligned at q = 0.
     Figure geoms 1 / 1, floor 2 / 2, stand 0 / 0 (visual). Generated once from a leg table; edit freely. -->
<mujoco model="hexapod">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002"/>
  <visual>
    <global offwidth="640" offheight="480"/>
  </visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.32 0.34 0.36" rgb2="0.26 0.28 0.30" width="256" height="256"/>
    <material name="floor" texture="grid" texrepeat="8 8"/>
    <material name="shell" rgba="0.3 0.55 0.8 1"/>
    <material name="servo" rgba="0.12 0.12 0.14 1"/>
    <material name="stand" rgba="0.5 0.5 0.5 1"/>
  </asset>
  <default>
    <joint damping="0.5" armature="0.02" frictionloss="0.02"/>
    <geom contype="1" conaffinity="1" material="shell" density="500"/>
    <position kp="10" forcerange="-1.5 1.5" inheritrange="1"/>
    <default class="servo">
      <geom material="servo"/>
    </default>
  </default>
  <worldbody>
    <light pos="0.5 -0.5 1.0" dir="-0.5 0.5 -1" directional="true"/>
    <geom name="floor" type="plane" size="1 1 0.05" material="floor" contype="2" conaffinity="2"/>
    <geom name="stand" type="cylinder" fromto="0 0 0 0 0 0.14" size="0.02" material="stand" contype="0" conaffinity="0"/>
    <body name="body_link" pos="0 0 0.16">
      <geom name="body" type="box" size="0.1 0.055 0.018"/>
      <geom name="head" type="sphere" pos="0.11 0 0.01" size="0.022"/>
    <body name="lf_coxa_link" pos="0.085 0.05 0">
      <joint name="lf_coxa" axis="0 0 1" range="-0.8 0.8"/>
      <geom name="lf_coxa_servo" class="servo" type="sphere" pos="0 0 0" size="0.014"/>
      <geom name="lf_coxa" type="capsule" fromto="0.0113137 0.0113137 0 0.0212132 0.0212132 0" size="0.009"/>
      <body name="lf_femur_link" pos="0.0212132 0.0212132 0">
        <joint name="lf_femur" axis="0.707107 -0.707107 0" range="-1.2 1.3"/>
        <geom name="lf_femur_servo" class="servo" type="sphere" pos="0 0 0" size="0.013"/>
        <geom name="lf_femur" type="capsule" fromto="0.0113137 0.0113137 0 0.0410122 0.0410122 0" size="0.01"/>
        <body name="lf_tibia_link" pos="0.0494975 0.0494975 0">
          <joint name="lf_tibia" axis="0.707107 -0.707107 0" range="-1.3 1.0"/>
          <geom name="lf_knee" class="servo" type="sphere" pos="0 0 0" size="0.012"/>
          <geom name="lf_tibia" type="capsule" fromto="0 0 -0.016 0 0 -0.082" size="0.008"/>
          <geom name="lf_foot" type="sphere" pos="0 0 -0.09" size="0.01"/>
        </body>
      </body>
    </body>
    <body name="lm_coxa_link" pos="0 0.065 0">
      <joint name="lm_coxa" axis="0 0 1" range="-0.8 0.8"/>
      <geom name="lm_coxa_servo" class="servo" type="sphere" pos="0 0 0" size="0.014"/>
      <geom name="lm_coxa" type="capsule" fromto="9.79717e-19 0.016 0 1.83697e-18 0.03 0" size="0.009"/>
      <body name="lm_femur_link" pos="1.83697e-18 0.03 0">
        <joint name="lm_femur" axis="1 -6.12323e-17 0" range="-1.2 1.3"/>
        <geom name="lm_femur_servo" class="servo" type="sphere" pos="0 0 0" size="0.013"/>
        <geom name="lm_femur" type="capsule" fromto="9.79717e-19 0.016 0 3.55148e-18 0.058 0" size="0.01"/>
        <body name="lm_tibia_link" pos="4.28626e-18 0.07 0">
          <joint name="lm_tibia" axis="1 -6.12323e-17 0" range="-1.3 1.0"/>
          <geom name="lm_knee" class="servo" type="sphere" pos="0 0 0" size="0.012"/>
          <geom name="lm_tibia" type="capsule" fromto="0 0 -0.016 0 0 -0.082" size="0.008"/>
          <geom name="lm_foot" type="sphere" pos="0 0 -0.09" size="0.01"/>
        </body>
      </body>
    </body>
    <body name="lr_coxa_link" pos="-0.085 0.05 0">
      <joint name="lr_coxa" axis="0 0 1" range="-0.8 0.8"/>
      <geom name="lr_coxa_servo" class="servo" type="sphere" pos="0 0 0" size="0.014"/>
      <geom name="lr_coxa" type="capsule" fromto="-0.0113137 0.0113137 0 -0.0212132 0.0212132 0" size="0.009"/>
      <body name="lr_femur_link" pos="-0.0212132 0.0212132 0">
        <joint name="lr_femur" axis="0.707107 0.707107 0" range="-1.2 1.3"/>
        <geom name="lr_femur_servo" class="servo" type="sphere" pos="0 0 0" size="0.013"/>
        <geom name="lr_femur" type="capsule" fromto="-0.0113137 0.0113137 0 -0.0410122 0.0410122 0" size="0.01"/>
        <body name="lr_tibia_link" pos="-0.0494975 0.0494975 0">
          <joint name="lr_tibia" axis="0.707107 0.707107 0" range="-1.3 1.0"/>
          <geom name="lr_knee" class="servo" type="sphere" pos="0 0 0" size="0.012"/>
          <geom name="lr_tibia" type="capsule" fromto="0 0 -0.016 0 0 -0.082" size="0.008"/>
          <geom name="lr_foot" type="sphere" pos="0 0 -0.09" size="0.01"/>
        </body>
      </body>
    </body>
    <body name="rf_coxa_link" pos="0.085 -0.05 0">
      <joint name="rf_coxa" axis="0 0 1" range="-0.8 0.8"/>
      <geom name="rf_coxa_servo" class="servo" type="sphere" pos="0 0 0" size="0.014"/>
      <geom name="rf_coxa" type="capsule" fromto="0.0113137 -0.0113137 0 0.0212132 -0.0212132 0" size="0.009"/>
      <body name="rf_femur_link" pos="0.0212132 -0.0212132 0">
        <joint name="rf_femur" axis="-0.707107 -0.707107 0" range="-1.2 1.3"/>
        <geom name="rf_femur_servo" class="servo" type="sphere" pos="0 0 0" size="0.013"/>
        <geom name="rf_femur" type="capsule" fromto="0.0113137 -0.0113137 0 0.0410122 -0.0410122 0" size="0.01"/>
        <body name="rf_tibia_link" pos="0.0494975 -0.0494975 0">
          <joint name="rf_tibia" axis="-0.707107 -0.707107 0" range="-1.3 1.0"/>
          <geom name="rf_knee" class="servo" type="sphere" pos="0 0 0" size="0.012"/>
          <geom name="rf_tibia" type="capsule" fromto="0 0 -0.016 0 0 -0.082" size="0.008"/>
          <geom name="rf_foot" type="sphere" pos="0 0 -0.09" size="0.01"/>
        </body>
      </body>
    </body>
    <body name="rm_coxa_link" pos="0 -0.065 0">
      <joint name="rm_coxa" axis="0 0 1" range="-0.8 0.8"/>
      <geom name="rm_coxa_servo" class="servo" type="sphere" pos="0 0 0" size="0.014"/>
      <geom name="rm_coxa" type="capsule" fromto="9.79717e-19 -0.016 0 1.83697e-18 -0.03 0" size="0.009"/>
      <body name="rm_femur_link" pos="1.83697e-18 -0.03 0">
        <joint name="rm_femur" axis="-1 -6.12323e-17 0" range="-1.2 1.3"/>
        <geom name="rm_femur_servo" class="servo" type="sphere" pos="0 0 0" size="0.013"/>
        <geom name="rm_femur" type="capsule" fromto="9.79717e-19 -0.016 0 3.55148e-18 -0.058 0" size="0.01"/>
        <body name="rm_tibia_link" pos="4.28626e-18 -0.07 0">
          <joint name="rm_tibia" axis="-1 -6.12323e-17 0" range="-1.3 1.0"/>
          <geom name="rm_knee" class="servo" type="sphere" pos="0 0 0" size="0.012"/>
          <geom name="rm_tibia" type="capsule" fromto="0 0 -0.016 0 0 -0.082" size="0.008"/>
          <geom name="rm_foot" type="sphere" pos="0 0 -0.09" size="0.01"/>
        </body>
      </body>
    </body>
    <body name="rr_coxa_link" pos="-0.085 -0.05 0">
      <joint name="rr_coxa" axis="0 0 1" range="-0.8 0.8"/>
      <geom name="rr_coxa_servo" class="servo" type="sphere" pos="0 0 0" size="0.014"/>
      <geom name="rr_coxa" type="capsule" fromto="-0.0113137 -0.0113137 0 -0.0212132 -0.0212132 0" size="0.009"/>
      <body name="rr_femur_link" pos="-0.0212132 -0.0212132 0">
        <joint name="rr_femur" axis="-0.707107 0.707107 0" range="-1.2 1.3"/>
        <geom name="rr_femur_servo" class="servo" type="sphere" pos="0 0 0" size="0.013"/>
        <geom name="rr_femur" type="capsule" fromto="-0.0113137 -0.0113137 0 -0.0410122 -0.0410122 0" size="0.01"/>
        <body name="rr_tibia_link" pos="-0.0494975 -0.0494975 0">
          <joint name="rr_tibia" axis="-0.707107 0.707107 0" range="-1.3 1.0"/>
          <geom name="rr_knee" class="servo" type="sphere" pos="0 0 0" size="0.012"/>
          <geom name="rr_tibia" type="capsule" fromto="0 0 -0.016 0 0 -0.082" size="0.008"/>
          <geom name="rr_foot" type="sphere" pos="0 0 -0.09" size="0.01"/>
        </body>
      </body>
    </body>
    </body>
  </worldbody>
  <contact>
    <!-- The body is welded to the world (no parent-child filter): exclude it from each coxa and femur link,
         and each coxa from its tibia (servo chain two links apart). -->
    <exclude body1="body_link" body2="lf_coxa_link"/>
    <exclude body1="body_link" body2="lf_femur_link"/>
    <exclude body1="lf_coxa_link" body2="lf_tibia_link"/>
    <exclude body1="body_link" body2="lm_coxa_link"/>
    <exclude body1="body_link" body2="lm_femur_link"/>
    <exclude body1="lm_coxa_link" body2="lm_tibia_link"/>
    <exclude body1="body_link" body2="lr_coxa_link"/>
    <exclude body1="body_link" body2="lr_femur_link"/>
    <exclude body1="lr_coxa_link" body2="lr_tibia_link"/>
    <exclude body1="body_link" body2="rf_coxa_link"/>
    <exclude body1="body_link" body2="rf_femur_link"/>
    <exclude body1="rf_coxa_link" body2="rf_tibia_link"/>
    <exclude body1="body_link" body2="rm_coxa_link"/>
    <exclude body1="body_link" body2="rm_femur_link"/>
    <exclude body1="rm_coxa_link" body2="rm_tibia_link"/>
    <exclude body1="body_link" body2="rr_coxa_link"/>
    <exclude body1="body_link" body2="rr_femur_link"/>
    <exclude body1="rr_coxa_link" body2="rr_tibia_link"/>
  </contact>
  <actuator>
    <position name="lf_coxa_act" joint="lf_coxa"/>
    <position name="lf_femur_act" joint="lf_femur"/>
    <position name="lf_tibia_act" joint="lf_tibia"/>
    <position name="lm_coxa_act" joint="lm_coxa"/>
    <position name="lm_femur_act" joint="lm_femur"/>
    <position name="lm_tibia_act" joint="lm_tibia"/>
    <position name="lr_coxa_act" joint="lr_coxa"/>
    <position name="lr_femur_act" joint="lr_femur"/>
    <position name="lr_tibia_act" joint="lr_tibia"/>
    <position name="rf_coxa_act" joint="rf_coxa"/>
    <position name="rf_femur_act" joint="rf_femur"/>
    <position name="rf_tibia_act" joint="rf_tibia"/>
    <position name="rm_coxa_act" joint="rm_coxa"/>
    <position name="rm_femur_act" joint="rm_femur"/>
    <position name="rm_tibia_act" joint="rm_tibia"/>
    <position name="rr_coxa_act" joint="rr_coxa"/>
    <position name="rr_femur_act" joint="rr_femur"/>
    <position name="rr_tibia_act" joint="rr_tibia"/>
  </actuator>
</mujoco>
