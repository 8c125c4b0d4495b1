<!--
  A small X-frame quadrotor in 3-D: one free-floating body (free joint `root`), four
  rotors on the diagonals, each a `motor` on a rotor site with thrust along body z and
  the rotor's reaction torque about it (gear = 0 0 1 0 0 ±c). The derived model's state
  is (qpos, qvel) = (p, quaternion, v, ω): 7 + 6 entries, p and v in world axes, ω in
  the body frame (MuJoCo's free joint).

      m v' = R e3 (T1 + T2 + T3 + T4) − m g e3
      J ω' = τ − ω × J ω,   τ = Σ_i (r_i × T_i e3) + Σ_i ±c T_i e3

  Mass 0.8 kg, inertia diag(0.0065, 0.0065, 0.012) kg m² (an explicit inertial at the
  body origin: a 250-class frame with a 4-cell battery), arm length 0.15 m (rotors at
  (±0.106, ±0.106, 0)), reaction-torque coefficient c = 0.016 m, each rotor's thrust
  in [0, 4] N: thrust-to-weight 16 / 7.85 = 2.04. RK4 with a 2 ms step.

  The site `centre` (body origin) is what the barriers guard and the goal refers to;
  its size 0.22 m (rotor reach 0.15 m plus a 0.065 m propeller) is the robot's radius
  that the barriers add to each obstacle.

  Obstacles are the scenario's, added when the model is loaded: spheres at their world
  positions, circles as vertical pillars; they collide with the robot's geoms
  (contype 1).
-->
<mujoco model="quadrotor">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="RK4" gravity="0 0 -9.81"/>

  <default>
    <default class="robot">
      <geom contype="1" conaffinity="1" condim="3" density="0" rgba="0.2 0.4 0.9 1"/>
    </default>
    <default class="visual">
      <geom contype="0" conaffinity="0" group="1" density="0"/>
    </default>
  </default>

  <worldbody>
    <light pos="0 -6 6" dir="0 1 -1" directional="true"/>
    <geom name="floor" type="plane" pos="0 0 0" size="10 10 0.1" contype="0" conaffinity="0" rgba="0.8 0.8 0.8 1"/>

    <body name="quadrotor" pos="0 0 1.5">
      <freejoint name="root"/>
      <inertial pos="0 0 0" mass="0.8" diaginertia="0.0065 0.0065 0.012"/>
      <geom name="hub" class="robot" type="box" size="0.06 0.04 0.025"/>
      <geom name="arm_a" class="robot" type="capsule" fromto="-0.106 -0.106 0 0.106 0.106 0" size="0.01"/>
      <geom name="arm_b" class="robot" type="capsule" fromto="-0.106 0.106 0 0.106 -0.106 0" size="0.01"/>
      <geom name="prop_1" class="visual" type="cylinder" pos="0.106 -0.106 0.02" size="0.065 0.004" rgba="0.9 0.5 0.1 0.8"/>
      <geom name="prop_2" class="visual" type="cylinder" pos="-0.106 0.106 0.02" size="0.065 0.004" rgba="0.9 0.5 0.1 0.8"/>
      <geom name="prop_3" class="visual" type="cylinder" pos="0.106 0.106 0.02" size="0.065 0.004" rgba="0.1 0.7 0.3 0.8"/>
      <geom name="prop_4" class="visual" type="cylinder" pos="-0.106 -0.106 0.02" size="0.065 0.004" rgba="0.1 0.7 0.3 0.8"/>
      <site name="centre" pos="0 0 0" size="0.22" rgba="0.2 0.4 0.9 0.1"/>
      <site name="rotor_1" pos="0.106 -0.106 0"/>
      <site name="rotor_2" pos="-0.106 0.106 0"/>
      <site name="rotor_3" pos="0.106 0.106 0"/>
      <site name="rotor_4" pos="-0.106 -0.106 0"/>
    </body>
  </worldbody>

  <actuator>
    <!-- Rotors 1, 2 spin one way (reaction +c), 3, 4 the other (−c). -->
    <motor name="thrust_1" site="rotor_1" gear="0 0 1 0 0 0.016" ctrlrange="0 4"/>
    <motor name="thrust_2" site="rotor_2" gear="0 0 1 0 0 0.016" ctrlrange="0 4"/>
    <motor name="thrust_3" site="rotor_3" gear="0 0 1 0 0 -0.016" ctrlrange="0 4"/>
    <motor name="thrust_4" site="rotor_4" gear="0 0 1 0 0 -0.016" ctrlrange="0 4"/>
  </actuator>
</mujoco>
