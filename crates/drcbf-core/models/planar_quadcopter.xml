<!--
  The paper's planar quadcopter (Sec. IV, eq. Quadkinematics) in MuJoCo's x-z plane
  (the paper's y is MuJoCo's z):
      x''  = (T_r + T_l)/m sin(th)
      y''  = (T_r + T_l)/m cos(th) - g
      th'' = (T_r - T_l) L / J
  Joints: slide `x` (world x), slide `y` (world z), hinge `theta` about world +y through
  the centre of mass. A rotation th about +y maps body z to (sin th, 0, cos th), matching
  the first two equations. A thrust T along body z applied at body (p, 0, 0) gives the
  torque -p T about +y, so the rotor called "right" (`rotor_r`) sits at body x = -L and
  `rotor_l` at body x = +L. Viewing direction: seen from +y looking towards -y (camera on
  the +y side), world +x points to the viewer's LEFT and th is counter-clockwise-positive,
  `rotor_r` on the viewer's right; in the common view from -y (x to the right, z up) th is
  clockwise-positive and `rotor_r` appears on the left.

  m and J come from the explicit inertial (J = inertia about the hinge axis y), L from the
  rotor site positions, T_max from the thrust actuators' ctrlrange, g from option/gravity:
  drcbf::sim reads all of them from the compiled model. Thrust motors have gain 1 and gear
  along the site z axis (= body z). No joint damping, armature or friction. RK4 with a
  1 ms step keeps MuJoCo's integration error far below the conformance tolerances.

  Obstacles are cylinders named obstacle_<i> inside the frame `obstacle_plane`, whose
  rotation maps the frame's (x, y, 0) to world (x, 0, z) and the cylinder axis onto y,
  so obstacles are circles in the x-z plane written with paper coordinates (x, y).
-->
<mujoco model="planar_quadcopter">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="RK4" gravity="0 0 -9.81"/>

  <!-- Reference circle, start state and obstacles are the scenario's
       (scenarios/quadcopter.toml): the obstacle block below (four on the circle of
       radius 2 about the origin) is a placeholder that every scenario replaces. -->

  <default>
    <default class="robot">
      <geom contype="1" conaffinity="1" condim="3" rgba="0.2 0.4 0.9 1"/>
    </default>
    <default class="visual">
      <geom contype="0" conaffinity="0" group="1"/>
    </default>
    <default class="obstacle">
      <geom type="cylinder" size="0.3 0.25" contype="2" conaffinity="1" condim="3" rgba="0.85 0.25 0.2 0.6"/>
    </default>
  </default>

  <worldbody>
    <light pos="0 -6 3" dir="0 1 0" directional="true"/>
    <geom name="floor" type="plane" pos="0 0 -3" size="10 10 0.1" contype="0" conaffinity="0" rgba="0.8 0.8 0.8 1"/>

    <body name="robot" pos="0 0 0">
      <joint name="x" type="slide" axis="1 0 0"/>
      <joint name="y" type="slide" axis="0 0 1"/>
      <joint name="theta" type="hinge" axis="0 1 0"/>
      <inertial pos="0 0 0" mass="0.5" diaginertia="0.0025 0.005 0.0025"/>
      <geom name="frame" class="robot" type="box" size="0.2 0.03 0.02"/>
      <geom name="prop_r" class="visual" type="cylinder" pos="-0.2 0 0.03" size="0.06 0.005" rgba="0.9 0.5 0.1 1"/>
      <geom name="prop_l" class="visual" type="cylinder" pos="0.2 0 0.03" size="0.06 0.005" rgba="0.1 0.7 0.3 1"/>
      <site name="rotor_r" pos="-0.2 0 0"/>
      <site name="rotor_l" pos="0.2 0 0"/>
    </body>

    <frame name="obstacle_plane" euler="1.5707963267948966 0 0">
      <geom name="obstacle_0" class="obstacle" pos="1.4142135623730951 1.4142135623730951 0" size="0.3"/>
      <geom name="obstacle_1" class="obstacle" pos="-1.4142135623730951 1.4142135623730951 0" size="0.3"/>
      <geom name="obstacle_2" class="obstacle" pos="-1.4142135623730951 -1.4142135623730951 0" size="0.3"/>
      <geom name="obstacle_3" class="obstacle" pos="1.4142135623730951 -1.4142135623730951 0" size="0.3"/>
    </frame>
  </worldbody>

  <actuator>
    <motor name="thrust_r" site="rotor_r" gear="0 0 1 0 0 0" ctrllimited="true" ctrlrange="0 10"/>
    <motor name="thrust_l" site="rotor_l" gear="0 0 1 0 0 0" ctrllimited="true" ctrlrange="0 10"/>
  </actuator>
</mujoco>
