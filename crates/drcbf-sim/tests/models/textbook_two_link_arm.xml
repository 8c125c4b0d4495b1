<!--
  A planar two-link arm in the world x-y plane: hinges `shoulder` and `elbow` about
  world z (angles from the x axis, counter-clockwise positive), the elbow at the end
  of link 1.

    link 1: length l1 = 1.0 m, mass m1 = 1.0 kg at lc1 = 0.5 m, inertia about its
            centre of mass (z) I1 = 0.02 kg m²
    link 2: length l2 = 0.8 m, mass m2 = 0.5 kg at lc2 = 0.4 m, I2 = 0.01 kg m²

  The explicit inertials fix m, lc and I exactly (the capsules are visual only: no
  mass, no contacts). Gravity g = 9.81 m/s² acts IN the plane, along world −y, so the
  arm has the textbook gravity torques G1 = (m1 lc1 + m2 l1) g cos q1 + m2 lc2 g cos(q1 + q2),
  G2 = m2 lc2 g cos(q1 + q2). No damping, armature, stiffness, friction or joint limits.
  Motors `tau1` (ctrlrange ±10 N m) and `tau2` (±5 N m), gear 1, on the hinges; the site
  `ee` is the end effector, at l2 along link 2.
  Used by crates/drcbf-sim/tests/mjcf_model/ (a test model, not the shipped
  models/two_link_arm.xml).
-->
<mujoco model="two_link_arm">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" gravity="0 -9.81 0"/>
  <default>
    <geom type="capsule" size="0.03" contype="0" conaffinity="0" mass="0"/>
  </default>
  <worldbody>
    <body name="link1" pos="0 0 0">
      <joint name="shoulder" type="hinge" axis="0 0 1"/>
      <inertial pos="0.5 0 0" mass="1.0" diaginertia="0.001 0.02 0.02"/>
      <geom fromto="0 0 0 1.0 0 0"/>
      <body name="link2" pos="1.0 0 0">
        <joint name="elbow" type="hinge" axis="0 0 1"/>
        <inertial pos="0.4 0 0" mass="0.5" diaginertia="0.0005 0.01 0.01"/>
        <geom fromto="0 0 0 0.8 0 0"/>
        <site name="ee" pos="0.8 0 0"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="tau1" joint="shoulder" gear="1" ctrlrange="-10 10"/>
    <motor name="tau2" joint="elbow" gear="1" ctrlrange="-5 5"/>
  </actuator>
</mujoco>
