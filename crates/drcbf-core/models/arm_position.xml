<!--
  The planar two-link arm of two_link_arm.xml (a SCARA: hinges `shoulder` and `elbow`
  about world z in the horizontal x–y plane; same links, inertials and joint damping)
  driven the way most arm models are: by position servos with force limits. Servo `p1`
  applies kp (u − q) − kv q̇ with kp = 30 N m/rad, kv = 3 N m s/rad to the shoulder,
  clipped to ±1.2 N m; `p2` on the elbow kp = 15, kv = 1.5, clipped to ±0.6 N m (tight
  on purpose: the limits bind while the arm reaches past the obstacle). The
  controls are joint-angle setpoints (ctrlrange ±π rad). The clip makes the torque
  affine in the setpoint only inside the state-dependent band
  u ∈ [q + (kv q̇ − F)/kp, q + (kv q̇ + F)/kp]: the derived model bounds the
  controls by it.
  The end effector is a sphere of radius 0.05 m at the site `ee`: it is what collides
  with the obstacles and what the barriers guard (the links pass above the obstacles).
  Obstacles are vertical cylinders of the class "obstacle" in the frame obstacle_plane.
-->
<mujoco model="arm_position">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="implicitfast" gravity="0 0 -9.81"/>
  <default>
    <default class="link">
      <geom type="capsule" size="0.03" contype="0" conaffinity="0" mass="0" rgba="0.2 0.4 0.9 1"/>
    </default>
    <default class="obstacle">
      <geom type="cylinder" size="0.5 0.1" contype="2" conaffinity="1" condim="3" rgba="0.85 0.25 0.2 0.6"/>
    </default>
  </default>
  <worldbody>
    <light pos="0 0 6" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="10 10 0.1" pos="0 0 -0.2" contype="0" conaffinity="0" rgba="0.8 0.8 0.8 1"/>
    <geom name="base" type="cylinder" size="0.08 0.1" pos="0 0 -0.1" contype="0" conaffinity="0" rgba="0.3 0.3 0.3 1"/>
    <body name="link1" pos="0 0 0">
      <joint name="shoulder" type="hinge" axis="0 0 1" damping="0.1"/>
      <inertial pos="0.5 0 0" mass="1.0" diaginertia="0.001 0.02 0.02"/>
      <geom class="link" fromto="0 0 0 1.0 0 0"/>
      <body name="link2" pos="1.0 0 0">
        <joint name="elbow" type="hinge" axis="0 0 1" damping="0.1"/>
        <inertial pos="0.4 0 0" mass="0.5" diaginertia="0.0005 0.01 0.01"/>
        <geom class="link" fromto="0 0 0 0.8 0 0"/>
        <geom name="hand" type="sphere" size="0.05" pos="0.8 0 0" mass="0" contype="1" conaffinity="1" rgba="1 0.8 0.1 1"/>
        <site name="ee" pos="0.8 0 0" size="0.05"/>
      </body>
    </body>
    <frame name="obstacle_plane" pos="0 0 0">
      <geom name="obstacle_0" class="obstacle" pos="1.2 0.8 0" size="0.2"/>
    </frame>
  </worldbody>
  <actuator>
    <position name="p1" joint="shoulder" kp="30" kv="3" ctrlrange="-3.14159 3.14159" forcerange="-1.2 1.2"/>
    <position name="p2" joint="elbow" kp="15" kv="1.5" ctrlrange="-3.14159 3.14159" forcerange="-0.6 0.6"/>
  </actuator>
</mujoco>
