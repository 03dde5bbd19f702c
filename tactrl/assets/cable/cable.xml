<!--
  Elastic-cable world of dissertation §3.4.1 (see README.md beside this file for units and choices).
  Plane of motion: x-y (horizontal here, so gravity does not act along the planar joints).
  Origin: the anchor point (the rod's axis). Lengths in m, masses in kg, stiffness in N/m or N*m/rad.
  Values marked "(config)" are overwritten at construction by tactrl.envs.CableEnv from conf/env/cable.yaml.
-->
<mujoco model="tactrl_cable">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast"/>

  <default>
    <geom contype="0" conaffinity="0"/>
    <site group="3"/>
  </default>

  <worldbody>
    <!-- Rigid frame: base plate with the tether, and the rod (anchor point) the cable passes over. -->
    <body name="frame" pos="0 0 0">
      <geom name="frame_base" type="box" size="0.14 0.01 0.01" pos="-0.08 -0.36 -0.02" rgba=".35 .35 .38 1"/>
      <geom name="frame_post" type="box" size="0.01 0.18 0.01" pos="-0.2 -0.18 -0.02" rgba=".35 .35 .38 1"/>
      <geom name="rod" type="cylinder" size="0.008 0.03" rgba=".7 .7 .72 1"/>
      <!-- sidesite on top of the rod: the cable goes up from the tether, over the rod, towards the gripper -->
      <site name="rod_side" pos="0 0.015 0" size="0.002"/>
      <site name="tether" pos="-0.08 -0.35 0" size="0.004" group="1" rgba=".9 .2 .2 1"/>
    </body>

    <!-- Gripper: kinematic (mocap), moved in the plane by the env's velocity commands. -->
    <body name="gripper" mocap="true" pos="0.2 0 0">
      <geom name="finger_top" type="box" size="0.012 0.014 0.004" pos="0 0 0.012" rgba=".25 .3 .75 .6"/>
      <geom name="finger_bottom" type="box" size="0.012 0.014 0.004" pos="0 0 -0.012" rgba=".25 .3 .75 .6"/>
      <geom name="palm" type="box" size="0.004 0.014 0.016" pos="0.016 0 0" rgba=".25 .3 .75 .6"/>
      <site name="pad_centre" pos="0 0 0.008" size="0.002"/>
      <!-- The rig, held through the compliant GelSight gel: in-plane translation + twist (config). -->
      <body name="rig" pos="0 0 0">
        <joint name="gel_x" type="slide" axis="1 0 0" stiffness="8000" damping="20"/>
        <joint name="gel_y" type="slide" axis="0 1 0" stiffness="8000" damping="20"/>
        <joint name="gel_twist" type="hinge" axis="0 0 1" stiffness="2" damping="0.005"/>
        <geom name="rig_body" type="box" size="0.02 0.008 0.008" pos="-0.008 0 0" mass="0.05" rgba=".85 .55 .2 1"/>
        <geom name="aruco" type="box" size="0.006 0.006 0.0005" pos="-0.008 0 0.0085" rgba="1 1 1 1"/>
        <site name="rig_cable" pos="-0.02 0 0" size="0.003" group="1" rgba=".9 .2 .2 1"/>
      </body>
    </body>
  </worldbody>

  <tendon>
    <!-- One-sided elastic cable: tension = k*(L - L0) for L > L0, slack below (springlength "0 L0"). -->
    <spatial name="cable" stiffness="40" springlength="0 0.55" damping="0.5" width="0.0025" rgba=".1 .1 .1 1">
      <site site="tether"/>
      <geom geom="rod" sidesite="rod_side"/>
      <site site="rig_cable"/>
    </spatial>
  </tendon>
</mujoco>
