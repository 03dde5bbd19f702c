<mujoco model="tactrl_page_flip_scene">
  <include file="page_flip.xml"/>
  <visual>
    <global offwidth="960" offheight="720"/>
    <headlight ambient=".4 .4 .4" diffuse=".6 .6 .6"/>
  </visual>
  <worldbody>
    <light name="key" pos="0.6 0.3 1.5" dir="-0.3 -0.1 -1" directional="true"/>
    <geom name="floor" type="plane" size="1.2 1.2 0.01" rgba=".8 .82 .8 1"/>
    <camera name="side" pos="1.3 0.05 0.42" xyaxes="0 1 0 -0.2 0 1" fovy="42"/>
    <camera name="persp" pos="0.9 0.9 0.8" xyaxes="-0.7 0.7 0 -0.35 -0.35 0.87" fovy="45"/>
  </worldbody>
</mujoco>
