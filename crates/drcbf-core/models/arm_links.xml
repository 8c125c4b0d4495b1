<!--
  The planar two-link arm of two_link_arm.xml (a SCARA: hinges `shoulder` and `elbow`
  about world z, links 1.0 m and 0.8 m, the same masses, inertias, damping and motors),
  with links that collide: each link is a capsule of radius 0.03 m with contact bits
  set, so MuJoCo's contacts (and a geometry barrier, kind = "geometry") see a link
  touch an obstacle, not only the hand. No obstacle frame or class: obstacles are
  placed with every contact bit (docs/mjcf.md).
-->
<mujoco model="arm_links">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="implicitfast" gravity="0 0 -9.81"/>
  <default>
    <default class="link">
      <geom type="capsule" size="0.03" contype="1" conaffinity="1" mass="0" rgba="0.2 0.4 0.9 1"/>
    </default>
  </default>
  <worldbody>
    <light pos="0 0 6" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="3 3 0.1" pos="0 0 -0.2" contype="0" conaffinity="0" rgba="0.8 0.8 0.8 1"/>
    <geom name="base" type="cylinder" size="0.08 0.1" pos="0 0 -0.1" contype="0" conaffinity="0" rgba="0.3 0.3 0.3 1"/>
    <body name="link1" pos="0 0 0">
      <joint name="shoulder" type="hinge" axis="0 0 1" damping="0.1"/>
      <inertial pos="0.5 0 0" mass="1.0" diaginertia="0.001 0.02 0.02"/>
      <geom name="upper_arm" class="link" fromto="0 0 0 1.0 0 0"/>
      <body name="link2" pos="1.0 0 0">
        <joint name="elbow" type="hinge" axis="0 0 1" damping="0.1"/>
        <inertial pos="0.4 0 0" mass="0.5" diaginertia="0.0005 0.01 0.01"/>
        <geom name="forearm" class="link" fromto="0 0 0 0.8 0 0"/>
        <geom name="hand" type="sphere" size="0.05" pos="0.8 0 0" mass="0" contype="1" conaffinity="1" rgba="1 0.8 0.1 1"/>
        <site name="ee" pos="0.8 0 0" size="0.05"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="tau1" joint="shoulder" gear="1" ctrlrange="-10 10"/>
    <motor name="tau2" joint="elbow" gear="1" ctrlrange="-5 5"/>
  </actuator>
</mujoco>
