//! What the MJCF tests share (included with `#[path]`).

/// A point mass on slides `x`, `y` (2 kg) with `joint_x` attributes on `x` and the
/// given actuators.
pub fn point_mass_variant(joint_x: &str, actuators: &str) -> String {
    format!(
        r#"<mujoco model="point_mass_variant">
  <option gravity="0 0 -9.81"/>
  <worldbody>
    <body pos="0 0 0.1">
      <joint name="x" type="slide" axis="1 0 0" {joint_x}/>
      <joint name="y" type="slide" axis="0 1 0"/>
      <inertial pos="0 0 0" mass="2" diaginertia="0.001 0.001 0.001"/>
    </body>
  </worldbody>
  <actuator>{actuators}</actuator>
</mujoco>"#
    )
}
