<mujoco model="tactrl_cable_scene">
  <include file="cable.xml"/>
  <visual>
    <global offwidth="640" offheight="480"/>
    <headlight ambient=".4 .4 .4" diffuse=".6 .6 .6"/>
  </visual>
  <worldbody>
    <light name="top" pos="0 0 1.2" dir="0 0 -1" directional="true"/>
    <geom name="table" type="plane" size="0.6 0.6 0.01" pos="0 0 -0.04" rgba=".85 .87 .85 1"/>
    <camera name="top" pos="0.05 -0.05 0.9" xyaxes="1 0 0 0 1 0" fovy="50"/>
  </worldbody>
</mujoco>
