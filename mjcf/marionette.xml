<!-- Marionette: the OP3-layout figure hung by its torso from a fixed stand (feet clear of the floor).
     Strings are visual-only tendons from the control bar. Free-base variant: marionette_free.xml. -->
<mujoco model="marionette">
  <include file="marionette_common.xml"/>
  <worldbody>
    <light pos="0.6 -0.6 1.4" dir="-0.5 0.5 -1" directional="true"/>
    <geom name="floor" type="plane" size="1 1 0.05" material="floor" contype="2" conaffinity="2"/>
    <geom name="stand_foot" class="prop" type="box" pos="-0.2 0 0.01" size="0.12 0.12 0.01"/>
    <geom name="stand_pole" class="prop" type="capsule" fromto="-0.2 0 0 -0.2 0 0.8" size="0.012"/>
    <geom name="stand_arm" class="prop" type="capsule" fromto="-0.2 0 0.8 0.02 0 0.8" size="0.01"/>
    <geom name="stand_hook" class="prop" type="capsule" fromto="-0.2 0 0.5 -0.056 0 0.5" size="0.008"/>
    <geom name="control_bar" class="prop" type="capsule" fromto="0.02 -0.16 0.8 0.02 0.16 0.8" size="0.008"/>
    <site name="bar_head" pos="0.0 0 0.8"/>
    <site name="bar_l" pos="0.02 0.16 0.8"/>
    <site name="bar_r" pos="0.02 -0.16 0.8"/>
    <site name="bar_lk" pos="0.02 0.05 0.8"/>
    <site name="bar_rk" pos="0.02 -0.05 0.8"/>
    <body name="body_link" pos="0 0 0.43">
      <include file="marionette_links.xml"/>
    </body>
  </worldbody>
  <tendon>
    <spatial class="string"><site site="bar_head"/><site site="head_top"/></spatial>
    <spatial class="string"><site site="bar_l"/><site site="l_hand"/></spatial>
    <spatial class="string"><site site="bar_r"/><site site="r_hand"/></spatial>
    <spatial class="string"><site site="bar_lk"/><site site="l_knee"/></spatial>
    <spatial class="string"><site site="bar_rk"/><site site="r_knee"/></spatial>
  </tendon>
</mujoco>
