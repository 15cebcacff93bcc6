<!-- The axis in a scene: floor, light, sky and a camera looking at the rocker plane. -->
<mujoco model="pam_axis_scene">
  <include file="linear_axis.xml"/>

  <statistic center="0 0 0.35" extent="1.0"/>

  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <global azimuth="90" elevation="-15"/>
  </visual>

  <asset>
    <texture type="skybox" builtin="gradient" rgb1="0.3 0.5 0.7" rgb2="0 0 0" width="512" height="3072"/>
    <texture type="2d" name="groundplane" builtin="checker" mark="edge" rgb1="0.2 0.3 0.4" rgb2="0.1 0.2 0.3"
             markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="groundplane" texture="groundplane" texuniform="true" texrepeat="5 5" reflectance="0.2"/>
  </asset>

  <worldbody>
    <light name="key_light" pos="0 -1.5 2.5" dir="0 0.5 -1" directional="true"/>
    <!-- Floor under the base plate; visual only like the rest of the axis. -->
    <geom name="floor" type="plane" size="0 0 0.05" pos="0 0 -0.1" material="groundplane"
          contype="0" conaffinity="0"/>
    <!-- Front view of the rocker plane (the x-z plane), from -y. -->
    <camera name="front" pos="0 -2.6 0.45" xyaxes="1 0 0 0 0 1" fovy="45"/>
  </worldbody>
</mujoco>
