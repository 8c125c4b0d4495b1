<!--
  The paper's Dubins car / unicycle (Sec. IV, eq. dubinskinematics):
      x' = cos(th) v_x - sin(th) v_y,   y' = sin(th) v_x + cos(th) v_y,   th' = omega
  with body-frame commands (v_x, v_y, omega).

  The robot is one rigid body on a planar joint chain (slide `x`, slide `y`, hinge `theta`
  about world z) above a visual-only floor. Three velocity servos with site transmission on
  the site `base` (at the body origin, on the hinge axis) track the commanded body-frame
  velocities: site transmission expresses gear in the site frame, so actuator `vx` drives the
  body-frame forward velocity, `vy` the body-frame lateral velocity and `omega` the yaw rate.
  Each servo applies kv (u - v), clipped to its forcerange; with the explicit inertial below
  the lag time constant is mass/kv = 1/20 = 0.05 s (translation) and Izz/kv = 0.01/0.2
  = 0.05 s (yaw). ctrlrange bounds the commanded velocities (the controller's input bounds).
  Gravity acts along -z, along which the body has no degree of freedom, so it does nothing.

  Obstacles are vertical cylinders on the world body, named obstacle_<i>, in the frame
  obstacle_plane: drcbf::sim::place_obstacles can replace them with generated geoms
  (class "obstacle", which supplies the half-height); their centre (x, y) and radius are read back from the model.
-->
<mujoco model="unicycle">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast" gravity="0 0 -9.81"/>

  <!-- Start, goal and obstacles are the scenario's (scenarios/dubins.toml): the
       obstacle block below is a placeholder that every scenario replaces. -->

  <default>
    <default class="robot">
      <geom contype="1" conaffinity="1" condim="3" rgba="0.2 0.4 0.9 1"/>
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
    <geom name="floor" type="plane" size="10 10 0.1" contype="0" conaffinity="0" rgba="0.8 0.8 0.8 1"/>

    <body name="robot" pos="0 0 0.1">
      <joint name="x" type="slide" axis="1 0 0"/>
      <joint name="y" type="slide" axis="0 1 0"/>
      <joint name="theta" type="hinge" axis="0 0 1"/>
      <!-- Explicit inertial: the servo lag (mass/kv, Izz/kv) does not depend on geom sizes. -->
      <inertial pos="0 0 0" mass="1" diaginertia="0.01 0.01 0.01"/>
      <!-- A round chassis: the barrier inflates each obstacle by this radius (read from the model). -->
      <geom name="chassis" class="robot" type="cylinder" size="0.1 0.05"/>
      <geom name="nose" class="visual" type="box" pos="0.08 0 0.055" size="0.03 0.02 0.01" rgba="1 0.8 0.1 1"/>
      <site name="base" pos="0 0 0"/>
    </body>

    <!-- The frame lifts obstacles so they stand on the floor; inside it a geom at
         (x, y, 0) is the circle of centre (x, y) in the plane. -->
    <frame name="obstacle_plane" pos="0 0 0.25">
      <geom name="obstacle_0" class="obstacle" pos="1.5 1.5 0" size="0.5"/>
    </frame>
  </worldbody>

  <actuator>
    <velocity name="vx" site="base" gear="1 0 0 0 0 0" kv="20" ctrlrange="-2 2" forcerange="-60 60"/>
    <velocity name="vy" site="base" gear="0 1 0 0 0 0" kv="20" ctrlrange="-2 2" forcerange="-60 60"/>
    <velocity name="omega" site="base" gear="0 0 0 0 0 1" kv="0.2" ctrlrange="-3 3" forcerange="-1 1"/>
  </actuator>
</mujoco>
