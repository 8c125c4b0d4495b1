//! What the loop shows its observers: each step as plain data ([`StepView`]), to
//! an [`Observer`] (the Rerun recorder is one; the loop knows nothing of recording).

use drcbf_core::filter::StepDiagnostics;
use drcbf_core::metrics::EpisodeSummary;
use drcbf_core::premise::PremiseStep;

use crate::Plant;

/// One step as observers see it.
pub struct StepView<'a> {
    /// Controller label.
    pub controller: &'a str,
    /// Step index.
    pub step: usize,
    /// Simulation time at the start of the step \[s\].
    pub time_secs: f64,
    /// Controller state read from MuJoCo.
    pub state: &'a [f64],
    /// The robot's position in the plane: `state[0..2]` for the built-in robots, the
    /// barrier site's position for an MJCF robot.
    pub position: [f64; 2],
    /// The guarded point's world position `[x, y, z]` (m) at `state`: the point the
    /// barriers act on. For an MJCF robot, the barrier site's position (MuJoCo's
    /// `site_xpos` at `state`, on the controller's model); for a built-in robot,
    /// its reference point, the planar position `state[0..2]` placed in the world
    /// on the plane of motion (`z = 0` for the ground robots, `y = 0` for the
    /// quadcopter).
    pub guarded_point: [f64; 3],
    /// The filter's diagnostics.
    pub diag: &'a StepDiagnostics,
    /// True per-obstacle violation probability `P_true(h(x, w) > 0)`.
    pub p_true: &'a [f64],
    /// Per-obstacle signed clearance \[m\].
    pub clearance: &'a [f64],
    /// Per-obstacle premise of the distributionally robust guarantee at this step.
    pub premise: &'a [PremiseStep],
    /// Whether MuJoCo clamped the control.
    pub saturated: bool,
    /// Names of obstacles in contact during the step.
    pub contacts: &'a [String],
    /// The plant (after the step), for drawing.
    pub plant: &'a Plant,
    /// While a stuck event is under way (path following: the speed below the
    /// threshold for at least the stuck time), when it began \[s\].
    pub stuck_since: Option<f64>,
}

/// Sees the loop.
pub trait Observer {
    /// Before the first step.
    fn on_start(&mut self, _controller: &str, _plant: &Plant) {}
    /// After each step.
    fn on_step(&mut self, _view: &StepView<'_>) {}
    /// At the end.
    fn on_end(&mut self, _controller: &str, _summary: &EpisodeSummary) {}
    /// Asked after each step: `true` stops the episode with
    /// [`EpisodeError::Interrupted`](super::EpisodeError::Interrupted).
    fn interrupted(&self) -> bool {
        false
    }
}

/// An observer that does nothing.
pub struct NoObserver;
impl Observer for NoObserver {}
