<mujoco model="paper_plant scene">
  <include file="paper_plant.xml"/>

  <statistic center="2 -1 0" extent="8"/>

  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <rgba haze="0.15 0.25 0.35 1"/>
    <global azimuth="90" elevation="-90"/>
  </visual>

  <asset>
    <texture type="skybox" builtin="gradient" rgb1="0.3 0.5 0.7" rgb2="0 0 0" width="512"
             height="3072"/>
    <texture type="2d" name="groundplane" builtin="checker" mark="edge" rgb1="0.2 0.3 0.4"
             rgb2="0.1 0.2 0.3" markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="groundplane" texture="groundplane" texuniform="true" texrepeat="1 1"
              reflectance="0.2"/>
  </asset>

  <worldbody>
    <light pos="0 0 10" dir="0 0 -1" directional="true"/>
    <!-- Visual only: contacts are disabled in paper_plant.xml. -->
    <geom name="floor" size="0 0 0.05" pos="0 0 -0.2" type="plane" material="groundplane"
          contype="0" conaffinity="0"/>
    <site name="target" pos="0 0 0" type="cylinder" size="0.1 0.01" rgba="0.1 0.8 0.1 0.6"/>
    <camera name="top" pos="2 -1 12" xyaxes="1 0 0 0 1 0"/>
  </worldbody>
</mujoco>
