<!-- Marionette with a free base (no stand) for previews that follow the source's root motion. -->
<mujoco model="marionette_free">
  <include file="marionette_common.xml"/>
  <worldbody>
    <light pos="0.6 -0.6 1.4" dir="-0.5 0.5 -1" directional="true"/>
    <geom name="floor" type="plane" size="2 2 0.05" material="floor" contype="2" conaffinity="2"/>
    <body name="body_link" pos="0 0 0.29">
      <freejoint name="root"/>
      <include file="marionette_links.xml"/>
    </body>
  </worldbody>
</mujoco>
