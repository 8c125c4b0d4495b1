//! Entity paths of a drcbf recording, defined here and nowhere else.
//!
//! Several controllers run side by side in one recording, so everything that
//! depends on a controller sits under its name. Names (`<controller>`,
//! `<obstacle>`, `<geom>`) are single path parts: they are stored unescaped, so a
//! name containing `/` or spaces stays one part (the viewer shows it escaped).
//!
//! | Entity path | Archetype | Logged | Content |
//! |---|---|---|---|
//! | `world` | `ViewCoordinates` | static | right-handed, Z up (MuJoCo's frame) |
//! | `world/floor` | `Boxes3D` (flat) | static | the floor plane |
//! | `world/obstacles/<obstacle>` | `Ellipsoids3D` / `Boxes3D` / `Capsules3D` / `Cylinders3D` | static | obstacle geometry, world frame |
//! | `world/obstacles/<obstacle>/band` | `LineStrips3D` | static | inner and outer ring of the noisy region |
//! | `world/goal` | `LineStrips3D` | static | ring of the goal tolerance and a pole out of the plane |
//! | `world/goal/label` | `Points3D` | static | the pole's tip, labelled `goal` |
//! | `world/obstacles/<obstacle>/label` | `Points3D` | static | the obstacle's name, in front of it |
//! | `world/reference` | `LineStrips3D` | static | reference path |
//! | `world/<controller>/robot/<geom>` | shape + `Transform3D` | shape static, pose per step | robot geoms in their local frame, posed each step |
//! | `world/<controller>/trajectory` | `LineStrips3D` | per step | path so far (thinned past a point budget) |
//! | `plots/<controller>/h/<obstacle>` | `Scalars` (+ `SeriesLines` static) | per step | barrier value h(x), safe when ≤ 0 |
//! | `plots/<controller>/risk/<obstacle>` | `Scalars` (+ `SeriesLines`) | per step | risk R(x) = ρ(h(x, w_1..w_N)) on the step's samples, every filter |
//! | `plots/<controller>/row_value/<obstacle>` | `Scalars` (+ `SeriesLines`) | per step | what the QP row keeps ≤ 0 when it is not R: ψ (high-order), ρ(ψ_m) (`ho-dr-cbf-approx`), h (`cbf`), the (DR) CVaR of the per-sample φ_m (`cvar-cbc`) |
//! | `plots/<controller>/premise/w1/<obstacle>` | `Scalars` (+ `SeriesLines`) | per step | W1 from the world's law to the controller's samples (the guarantee needs ≤ ε) |
//! | `plots/<controller>/premise/held/<obstacle>` | `Scalars` (+ `SeriesLines`) | per step | 1 when the premise held (W1 ≤ ε, no mass outside the support, R ≤ 0), else 0 |
//! | `plots/<controller>/var/<obstacle>` | `Scalars` (+ `SeriesLines`) | per step | value at risk (when the measure has one) |
//! | `plots/<controller>/slack/<obstacle>` | `Scalars` (+ `SeriesLines`) | per step | barrier-condition value ∇R·ẋ + κR (≤ 0 when met) |
//! | `plots/<controller>/row/<obstacle>` | `Scalars` (+ `SeriesLines`) | per step | the QP row's state: 0 inactive, 1 active (it bound the input), 2 relaxed (the hard QP was infeasible and the row got a slack) |
//! | `world/<controller>/rows/<obstacle>` | `Points3D` | when the row's state changes | a mark on the obstacle, in the controller's colour, labelled `active` or `relaxed` while the row is; cleared when it is inactive (obstacles without geometry, such as state bounds, get no mark) |
//! | `plots/<controller>/u_nom/<i>` | `Scalars` (+ `SeriesLines`) | per step | nominal control, component i |
//! | `plots/<controller>/u/<i>` | `Scalars` (+ `SeriesLines`) | per step | filtered control, component i |
//! | `plots/<controller>/delta` | `Scalars` (+ `SeriesLines`) | per step | CLF relaxation δ |
//! | `plots/<controller>/qp_status` | `Scalars` (+ `SeriesLines`) | per step | QP status code |
//! | `plots/<controller>/solve_time_us/risk` | `Scalars` (+ `SeriesLines`) | per step | risk program solve time, µs |
//! | `plots/<controller>/solve_time_us/qp` | `Scalars` (+ `SeriesLines`) | per step | control QP solve time, µs |
//! | `plots/<controller>/guarded_point/<x\|y\|z>` | `Scalars` (+ `SeriesLines`) | per step | world position of the point the barriers guard (an MJCF robot's site; a built-in robot's planar position on its plane of motion), m |
//! | `plots/limits/zero` | `Scalars` (+ `SeriesLines`) | first and last step | the 0 line of the h(x, 0) and R(x) views |
//! | `plots/limits/epsilon` | `Scalars` (+ `SeriesLines`) | first and last step | the ε line of the premise W1 view |
//! | `events/<controller>` | `TextLog` | when it happens | fallback, collision, saturation, QP status change, episode end (in the controller's colour) |
//! | `legend` | `TextDocument` (markdown) | static | colour → controller (with its outcome at the end), scenario, α, ε, N, seed |
//!
//! Every controller has one colour ([`crate::controller_colour`]), used
//! for its robot, trajectory, series and events; series are named after their
//! controller (`cbf · h obstacle_0`). The recording also carries a blueprint (a
//! separate store, see [`crate::blueprint`]).
//!
//! Timelines: `step` (sequence) and `sim_time` (duration, seconds), set per step
//! on the logging thread.

use crate::rerun::{EntityPath, EntityPathPart};

/// Name of the sequence timeline: the control step index.
pub const TIMELINE_STEP: &str = "step";
/// Name of the duration timeline: simulated time in seconds.
pub const TIMELINE_SIM_TIME: &str = "sim_time";

/// Root of the 3D scene.
pub const WORLD: &str = "world";
/// Root of the time-series plots.
pub const PLOTS: &str = "plots";
/// Root of the text event logs.
pub const EVENTS: &str = "events";

/// Root of the legend text document.
pub const LEGEND: &str = "legend";
/// Controller-independent reference lines under `plots/limits`. A controller
/// may not be named `limits`, or its series would mix with them.
pub const LIMITS: &str = "limits";
/// Name of the 0 line under `plots/limits`.
pub const LIMIT_ZERO: &str = "zero";
/// Name of the ε line under `plots/limits`.
pub const LIMIT_EPSILON: &str = "epsilon";

/// Second-level names under `world` that are not controllers. A controller may
/// not use one of these names, or its entities would mix with the scene's.
pub const RESERVED_WORLD_CHILDREN: [&str; 4] = ["floor", "obstacles", "goal", "reference"];

/// Builds a path from unescaped parts.
fn path<const N: usize>(parts: [&str; N]) -> EntityPath {
    EntityPath::new(parts.into_iter().map(EntityPathPart::from).collect())
}

/// `world`: carries the view coordinates.
pub fn world() -> EntityPath {
    path([WORLD])
}

/// `world/floor`.
pub fn floor() -> EntityPath {
    path([WORLD, "floor"])
}

/// `world/obstacles/<obstacle>`.
pub fn obstacle(obstacle: &str) -> EntityPath {
    path([WORLD, "obstacles", obstacle])
}

/// `world/obstacles/<obstacle>/band`.
pub fn obstacle_band(obstacle: &str) -> EntityPath {
    path([WORLD, "obstacles", obstacle, "band"])
}

/// `world/obstacles/<obstacle>/label`: the name, on a point in front of it.
pub fn obstacle_label(obstacle: &str) -> EntityPath {
    path([WORLD, "obstacles", obstacle, "label"])
}

/// `world/goal`: a ring of the goal tolerance and a pole out of the plane.
pub fn goal() -> EntityPath {
    path([WORLD, "goal"])
}

/// `world/goal/label`: the point at the pole's tip, labelled `goal`.
pub fn goal_label() -> EntityPath {
    path([WORLD, "goal", "label"])
}

/// `world/reference`.
pub fn reference() -> EntityPath {
    path([WORLD, "reference"])
}

/// `world/<controller>/robot/<geom>`.
pub fn robot_geom(controller: &str, geom: &str) -> EntityPath {
    path([WORLD, controller, "robot", geom])
}

/// `world/<controller>/trajectory`.
pub fn trajectory(controller: &str) -> EntityPath {
    path([WORLD, controller, "trajectory"])
}

/// `plots/<controller>/h/<obstacle>`.
pub fn h(controller: &str, obstacle: &str) -> EntityPath {
    path([PLOTS, controller, "h", obstacle])
}

/// `plots/<controller>/risk/<obstacle>`.
pub fn risk(controller: &str, obstacle: &str) -> EntityPath {
    path([PLOTS, controller, "risk", obstacle])
}

/// `plots/<controller>/row_value/<obstacle>`.
pub fn row_value(controller: &str, obstacle: &str) -> EntityPath {
    path([PLOTS, controller, "row_value", obstacle])
}

/// `plots/<controller>/premise/w1/<obstacle>`.
pub fn premise_w1(controller: &str, obstacle: &str) -> EntityPath {
    path([PLOTS, controller, "premise", "w1", obstacle])
}

/// `plots/<controller>/premise/held/<obstacle>`.
pub fn premise_held(controller: &str, obstacle: &str) -> EntityPath {
    path([PLOTS, controller, "premise", "held", obstacle])
}

/// `plots/<controller>/var/<obstacle>`.
pub fn var(controller: &str, obstacle: &str) -> EntityPath {
    path([PLOTS, controller, "var", obstacle])
}

/// `plots/<controller>/slack/<obstacle>`.
pub fn slack(controller: &str, obstacle: &str) -> EntityPath {
    path([PLOTS, controller, "slack", obstacle])
}

/// `plots/<controller>/row/<obstacle>`.
pub fn row_state(controller: &str, obstacle: &str) -> EntityPath {
    path([PLOTS, controller, "row", obstacle])
}

/// `world/<controller>/rows/<obstacle>`.
pub fn row_mark(controller: &str, obstacle: &str) -> EntityPath {
    path([WORLD, controller, "rows", obstacle])
}

/// `plots/<controller>/u_nom/<i>`.
pub fn u_nom(controller: &str, i: usize) -> EntityPath {
    path([PLOTS, controller, "u_nom", &i.to_string()])
}

/// `plots/<controller>/u/<i>`.
pub fn u(controller: &str, i: usize) -> EntityPath {
    path([PLOTS, controller, "u", &i.to_string()])
}

/// `plots/<controller>/delta`.
pub fn delta(controller: &str) -> EntityPath {
    path([PLOTS, controller, "delta"])
}

/// `plots/<controller>/qp_status`.
pub fn qp_status(controller: &str) -> EntityPath {
    path([PLOTS, controller, "qp_status"])
}

/// `plots/<controller>/solve_time_us/risk`.
pub fn solve_time_us_risk(controller: &str) -> EntityPath {
    path([PLOTS, controller, "solve_time_us", "risk"])
}

/// `plots/<controller>/solve_time_us/qp`.
pub fn solve_time_us_qp(controller: &str) -> EntityPath {
    path([PLOTS, controller, "solve_time_us", "qp"])
}

/// `plots/<controller>/guarded_point/<axis>`, `axis` one of `x`, `y`, `z`.
pub fn guarded_point(controller: &str, axis: &str) -> EntityPath {
    path([PLOTS, controller, "guarded_point", axis])
}

/// `plots/limits/<name>`: a horizontal reference line.
pub fn limit(name: &str) -> EntityPath {
    path([PLOTS, LIMITS, name])
}

/// `events`: root of the event logs.
pub fn events_root() -> EntityPath {
    path([EVENTS])
}

/// `legend`.
pub fn legend() -> EntityPath {
    path([LEGEND])
}

/// `events/<controller>`.
pub fn events(controller: &str) -> EntityPath {
    path([EVENTS, controller])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_render_as_documented() {
        assert_eq!(obstacle("o1").to_string(), "/world/obstacles/o1");
        assert_eq!(obstacle_band("o1").to_string(), "/world/obstacles/o1/band");
        assert_eq!(
            robot_geom("cbf", "body").to_string(),
            "/world/cbf/robot/body"
        );
        assert_eq!(u_nom("cbf", 1).to_string(), "/plots/cbf/u_nom/1");
        assert_eq!(
            solve_time_us_qp("dr").to_string(),
            "/plots/dr/solve_time_us/qp"
        );
        assert_eq!(events("dr").to_string(), "/events/dr");
        assert_eq!(
            guarded_point("dr", "z").to_string(),
            "/plots/dr/guarded_point/z"
        );
    }

    #[test]
    fn a_name_with_a_slash_stays_one_part() {
        assert_eq!(obstacle("a/b").len(), 3);
    }
}
