<!--
  A wheeled differential-drive robot: a round chassis on a free joint (all six degrees of
  freedom), two driven wheels on hinges and a passive caster, on a floor with friction.
  Nothing holds the chassis in the plane or makes it go where the controller thinks: it
  moves only because the wheels push on the floor through MuJoCo contacts, so it can slip,
  scrub and lag like a real base.

  The controller's model is the standard (non-holonomic) unicycle
      x' = v cos(th),   y' = v sin(th),   th' = omega
  with inputs (v, omega) mapped to wheel speeds
      omega_L = (v - omega b/2) / r,   omega_R = (v + omega b/2) / r
  (r = wheel radius = size[0] of geom `wheel_l`, b = track = distance between the wheel
  bodies). drcbf::sim reads r and b from this file; the custom numerics below give the
  controller's look-ahead distance and input box.

  Contacts (stated, since they are the physics that can depart from the model):
  - wheels: condim 3 (normal + two tangential friction directions: rolling without
    lateral slip comes from this friction, not from a constraint), sliding friction 1.0,
    priority 1 so the wheel's friction and condim decide the wheel-floor pair (MuJoCo
    otherwise takes the max of the two geoms'). Low-friction scenarios lower the wheels'
    sliding friction and the wheels then slip.
  - caster: condim 1 (normal force only: frictionless, a ball that can roll any way),
    priority 1 so the floor's condim does not override it.
  - floor: condim 3, friction 1.0 (only used by pairs without a priority geom).
  Both wheels and the caster collide with the floor and with obstacles; the chassis disc
  (radius 0.2 m) encloses the wheels and the caster in the plane, so its radius is the
  robot's radius for the barriers.

  Wheel actuators are velocity servos (torque kv (u - q'), clipped to forcerange) on the
  wheel hinges. With the chassis mass reflected onto the wheel, (m/2) r^2 + I_wheel
  ~ 1.1 * 0.05^2 + 2.5e-4 = 3e-3 kg m^2, and kv = 1 N m s, the spin-up time constant is
  ~3 ms, well under the 10 ms control period (the actuator-lag mismatch knob scales kv).

  Obstacles are vertical cylinders on the world body, named obstacle_<i>, in the frame
  obstacle_plane (replaced by drcbf::sim::place_obstacles with the scenario's obstacles).
-->
<mujoco model="diffdrive">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast" gravity="0 0 -9.81"/>

  <!-- Start and goal are the scenario's (scenarios/diffdrive.toml); the model holds
       only what the controller reads of the robot itself. -->
  <custom>
    <!-- Look-ahead distance l (m): the barrier acts on p + l (cos th, sin th). -->
    <numeric name="lookahead_m" data="0.2"/>
    <!-- The controller's input box |v| <= v_max (m/s), |omega| <= omega_max (rad/s); it
         must map into the wheels' ctrlrange: (v_max + omega_max b/2)/r <= 20 rad/s. -->
    <numeric name="v_max_mps" data="0.6"/>
    <numeric name="omega_max_radps" data="2.5"/>
  </custom>

  <default>
    <default class="robot">
      <geom contype="1" conaffinity="1" condim="3" rgba="0.2 0.4 0.9 1"/>
    </default>
    <default class="wheel">
      <geom type="ellipsoid" size="0.05 0.05 0.015" zaxis="0 1 0" mass="0.2" condim="3"
            priority="1" friction="1.0 0.005 0.0001" contype="1" conaffinity="1" rgba="0.1 0.1 0.1 1"/>
      <joint type="hinge" axis="0 1 0" damping="0"/>
    </default>
    <default class="visual">
      <geom contype="0" conaffinity="0" group="1"/>
    </default>
    <default class="obstacle">
      <geom type="cylinder" size="0.5 0.25" contype="2" conaffinity="1" condim="3" rgba="0.85 0.25 0.2 0.6"/>
    </default>
  </default>

  <worldbody>
    <light pos="0 0 6" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="10 10 0.1" contype="1" conaffinity="1" condim="3"
          friction="1.0 0.005 0.0001" rgba="0.8 0.8 0.8 1"/>

    <!-- The chassis origin is the axle midpoint, at wheel-radius height. -->
    <body name="robot" pos="0 0 0.05">
      <freejoint name="root"/>
      <!-- Chassis disc: its bottom is 0.02 m above the floor, so only wheels and caster touch it. -->
      <geom name="chassis" class="robot" type="cylinder" size="0.2 0.03" pos="0 0 0.05" mass="2"/>
      <geom name="nose" class="visual" type="box" pos="0.17 0 0.085" size="0.03 0.02 0.005" rgba="1 0.8 0.1 1"/>
      <!-- Ballast (no contacts, mass only) puts the centre of mass 4 cm behind the axle, so
           the caster carries ~1/4 of the weight and the base cannot pitch forward when it
           brakes (it has no front support). -->
      <geom name="ballast" class="visual" type="box" size="0.04 0.08 0.01" pos="-0.1 0 0.035" mass="1.5" rgba="0.3 0.3 0.3 1"/>
      <!-- Caster: frictionless ball behind the axle, touching the floor. -->
      <geom name="caster" class="robot" type="sphere" size="0.02" pos="-0.15 0 -0.03" mass="0.05"
            condim="1" priority="1"/>
      <site name="base" pos="0 0 0"/>
      <body name="wheel_l_body" pos="0 0.15 0">
        <joint name="wheel_l" class="wheel"/>
        <geom name="wheel_l" class="wheel"/>
      </body>
      <body name="wheel_r_body" pos="0 -0.15 0">
        <joint name="wheel_r" class="wheel"/>
        <geom name="wheel_r" class="wheel"/>
      </body>
    </body>

    <frame name="obstacle_plane" pos="0 0 0.25">
      <geom name="obstacle_0" class="obstacle" pos="1.5 1.5 0" size="0.5"/>
    </frame>
  </worldbody>

  <actuator>
    <velocity name="wheel_l" joint="wheel_l" kv="1" ctrlrange="-20 20" forcerange="-3 3"/>
    <velocity name="wheel_r" joint="wheel_r" kv="1" ctrlrange="-20 20" forcerange="-3 3"/>
  </actuator>
</mujoco>
