<!--
  A point mass on the plane: slide joints `x` (world x) and `y` (world y) on one body
  of mass m = 2 kg, motors `ux`, `uy` (gear 1, ctrlrange ±2 N) on them. Gravity acts
  along −z, along which the body has no degree of freedom, so it does nothing. No
  damping, armature, stiffness or friction: the exact dynamics is the double
  integrator  ẍ = u_x/m, ÿ = u_y/m  (f = (v, 0), g = (0; I/m)).
  Used by crates/drcbf-sim/tests/mjcf_model/ (a test model, not the shipped
  models/point_mass.xml: 2 kg, no obstacle frame).
-->
<mujoco model="point_mass">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" gravity="0 0 -9.81"/>
  <worldbody>
    <body name="mass" pos="0 0 0.1">
      <joint name="x" type="slide" axis="1 0 0"/>
      <joint name="y" type="slide" axis="0 1 0"/>
      <inertial pos="0 0 0" mass="2" diaginertia="0.001 0.001 0.001"/>
      <geom type="sphere" size="0.05" contype="0" conaffinity="0"/>
      <site name="centre" pos="0 0 0"/>
    </body>
  </worldbody>
  <actuator>
    <motor name="ux" joint="x" gear="1" ctrlrange="-2 2"/>
    <motor name="uy" joint="y" gear="1" ctrlrange="-2 2"/>
  </actuator>
</mujoco>
