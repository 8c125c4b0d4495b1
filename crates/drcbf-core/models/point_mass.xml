<!--
  A point mass on two slide joints: the planar double integrator m (ẍ, ÿ) = (f_x, f_y),
  brought as an MJCF (robot = "mjcf"; no robot code in drcbf). Mass 1 kg, motors `fx`,
  `fy` (gear 1, ±2 N) on the slides; gravity acts along −z, where the body has no joint.
  The site `centre` (size 0.1, the ball's radius) is where the barriers act.
  Obstacles are vertical cylinders of the class "obstacle" in the frame obstacle_plane
  (placeholders: the scenario's obstacles replace them).
-->
<mujoco model="point_mass">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast" gravity="0 0 -9.81"/>
  <default>
    <default class="obstacle">
      <geom type="cylinder" size="0.5 0.25" contype="2" conaffinity="1" condim="3" rgba="0.85 0.25 0.2 0.6"/>
    </default>
  </default>
  <worldbody>
    <light pos="0 0 6" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="10 10 0.1" contype="0" conaffinity="0" rgba="0.8 0.8 0.8 1"/>
    <body name="mass" pos="0 0 0.1">
      <joint name="x" type="slide" axis="1 0 0"/>
      <joint name="y" type="slide" axis="0 1 0"/>
      <inertial pos="0 0 0" mass="1" diaginertia="0.01 0.01 0.01"/>
      <geom name="ball" type="sphere" size="0.1" contype="1" conaffinity="1" rgba="0.2 0.4 0.9 1"/>
      <site name="centre" size="0.1"/>
    </body>
    <frame name="obstacle_plane" pos="0 0 0.25">
      <geom name="obstacle_0" class="obstacle" pos="1.5 0 0" size="0.4"/>
    </frame>
  </worldbody>
  <actuator>
    <motor name="fx" joint="x" gear="1" ctrlrange="-2 2"/>
    <motor name="fy" joint="y" gear="1" ctrlrange="-2 2"/>
  </actuator>
</mujoco>
