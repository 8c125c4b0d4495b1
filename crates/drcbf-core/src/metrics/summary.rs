//! What an episode measured: the summary of one run, plain data that batches,
//! reports and recordings read.

use serde::Serialize;

use crate::filter::SampleSource;
use crate::outcome::Outcome;

/// What an episode measured.
#[derive(Debug, Clone, Serialize)]
pub struct EpisodeSummary {
    /// Scenario name.
    pub scenario: String,
    /// Controller label.
    pub controller: String,
    /// Seed.
    pub seed: u64,
    /// Outcome.
    pub outcome: Outcome,
    /// Why, in words.
    pub reason: String,
    /// Steps run.
    pub steps: usize,
    /// Simulated time \[s\].
    pub sim_time_secs: f64,
    /// Minimum signed clearance over the run and obstacles \[m\].
    pub min_clearance_m: f64,
    /// Steps where some obstacle's true violation probability exceeds 1 − α.
    pub steps_violating: usize,
    /// Steps where the filter's own risk `R(x)` of some obstacle was > 0. Under
    /// per-step sampling the row keeps R ≤ 0 for the samples of the step it was
    /// solved with; the next step's fresh samples re-estimate R, which can land above
    /// 0 by the sampling noise of the measure (`docs/math.md`, modelling notes).
    pub risk_positive_steps: usize,
    /// Largest `R(x)` over the run and obstacles.
    pub max_risk: f64,
    /// Where the controller's samples came from.
    pub samples: SampleSource,
    /// Obstacle-steps where the premise of the guarantee held ([`PremiseStep`]).
    pub premise_held: usize,
    /// Obstacle-steps where it did not (W1 > ε, mass outside the support, R > 0, or
    /// not evaluated).
    pub premise_failed: usize,
    /// Obstacle-steps where the premise could not be decided (planar noise: the
    /// W1 bounds straddle ε); neither held nor failed.
    #[serde(skip_serializing_if = "is_zero")]
    pub premise_undecided: usize,
    /// Obstacle-steps with the premise held and `P_true > 1 − α`: must be 0.
    pub theorem_violations: usize,
    /// The first of them, in words (step, time, obstacle, P_true, W1), if any.
    pub first_theorem_violation: Option<String>,
    /// Obstacle-steps where the premise on the support held
    /// ([`PremiseStep::holds_on_support`]).
    pub premise_on_support_held: usize,
    /// Obstacle-steps with it held and `P_true > 1 − α + P(w ∉ support)`: must be 0.
    pub support_bound_violations: usize,
    /// Obstacle-steps with the premise failed and `P_true > 1 − α` (not covered by
    /// the guarantee; reported apart from it).
    pub violations_outside_premise: usize,
    /// Obstacle-steps of the CVaR check: the premise held and the world's
    /// `CVaR_α(h)` at the state the controller read was computed exactly (measure
    /// `wasserstein-ball`, additive or scaled scalar noise).
    pub cvar_checked_steps: usize,
    /// Of those, steps with the world's CVaR above the filter's `R` (beyond
    /// rounding): must be 0 — the ball's worst case bounds every law inside it.
    pub cvar_check_violations: usize,
    /// Mean over the checked steps of `R − CVaR_world`: the conservatism the ball
    /// paid (NaN without checked steps).
    pub mean_cvar_slack: f64,
    /// The smallest `R − CVaR_world` over the checked steps (NaN without any).
    pub min_cvar_slack: f64,
    /// A baseline measure's own premise and promise, checked per obstacle-step
    /// ([`super::baselines`]); absent for every other measure.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub baseline: Option<super::baselines::BaselineCheck>,
    /// Mean and largest W1 between the world's law and the controller's samples
    /// over the evaluated obstacle-steps.
    pub mean_w1_to_samples: f64,
    /// Planar noise: the means of the W1 bounds `[lower, upper]` that decide its
    /// premise (absent without planar noise under the ball).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mean_w1_bounds: Option<[f64; 2]>,
    /// See `mean_w1_to_samples`.
    pub max_w1_to_samples: f64,
    /// Largest mass of the world's law outside the declared support.
    pub max_mass_outside_support: f64,
    /// Obstacle-steps measured against realised geometry (`world.realise`).
    pub realised_steps: usize,
    /// Of those, steps where MuJoCo's signed distance from the robot to the
    /// realised obstacle was < 0: physical violations of `h(x_t, w_t) ≤ 0`.
    pub realised_violations: usize,
    /// `Σ_t P_true(x_t)` over the same obstacle-steps: the expected number of
    /// physical violations (per-step realisation: independent Bernoulli trials).
    pub realised_expected: f64,
    /// `Σ_t P_true(1 − P_true)`: their variance as independent trials (per-step
    /// realisation); NaN for per-episode realisation, whose steps share one `w`
    /// and are no binomial count.
    pub realised_variance: f64,
    /// Largest true violation probability over the run.
    pub max_p_violation: f64,
    /// Largest `P_true` (at the state the controller read) over the steps where the
    /// premise held: how close to its promise `1 − α` the world came (`None`
    /// where the premise never held).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_p_premise_held: Option<f64>,
    /// Mean (over steps) of the largest per-obstacle true violation probability.
    pub mean_p_violation: f64,
    /// Steps in contact with an obstacle.
    pub collision_steps: usize,
    /// Why the collisions were counted by signed distance (`mj_geomDistance`: a
    /// robot geom inside an obstacle) rather than from MuJoCo's contacts, which
    /// cannot see them in this model (contacts disabled, or no contact bits meet);
    /// absent when contacts count them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub collisions_by_distance: Option<String>,
    /// Time to goal \[s\] (go-to-goal, when reached).
    pub time_to_goal_secs: Option<f64>,
    /// Tracking RMSE \[m\] (tracking scenarios).
    pub tracking_rmse_m: Option<f64>,
    /// Path metrics against the reference circle (tracking scenarios): cross-track
    /// error, laps, deviation at each obstacle, stuck events.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub path: Option<PathMetrics>,
    /// Path length \[m\].
    pub path_length_m: f64,
    /// Control effort `Σ ‖u‖² Δt`.
    pub control_effort: f64,
    /// Steps that needed the relaxed QP.
    pub relaxed_steps: u64,
    /// Steps that fell back to the clamped nominal.
    pub fallback_steps: u64,
    /// Per barrier row (in the order of the scenario's obstacles): the steps it was
    /// active (a positive dual) and the steps the relaxed QP put a slack on it. Which
    /// rows were active and relaxed at each step is in the step log (`--steps`).
    pub rows: Vec<RowCounts>,
    /// Steps where MuJoCo clamped the control.
    pub saturated_steps: usize,
    /// Filter latency (risk + QP) median \[µs\].
    pub latency_p50_us: f64,
    /// Filter latency 99th percentile \[µs\].
    pub latency_p99_us: f64,
    /// W1 distance of the true noise to the controller's nominal.
    pub shift_w1: f64,
    /// α of the chance constraint.
    pub alpha: f64,
}

/// How often one barrier row bound the filter's input over an episode.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RowCounts {
    /// The obstacle's name.
    pub name: String,
    /// Steps the row was active (its dual positive).
    pub active_steps: usize,
    /// Steps the relaxed QP used a slack on it (the hard QP was infeasible).
    pub relaxed_steps: usize,
    /// The largest slack it used (0 if never relaxed).
    pub max_slack: f64,
}

/// A stretch of time of at least the stuck time in which the robot stalled
/// ([`crate::control::PathFollowingSpec`]): its speed stayed below the stuck threshold,
/// or its net progress along the circle over the last window stayed below the
/// progress threshold.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct StuckEvent {
    /// When the stall began (speed or net progress below its threshold) \[s\].
    pub start_secs: f64,
    /// How long it lasted \[s\] (to the end of the run if it never recovered).
    pub duration_secs: f64,
}

/// Path metrics of a tracking run against its reference circle (true state).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PathMetrics {
    /// Cross-track error `|‖p − c‖ − R|`, RMSE over all steps \[m\].
    pub cross_track_rmse_m: f64,
    /// The same over the steps farther than two barrier radii (inflated radius) from
    /// every obstacle's centre \[m\] (NaN if there were none).
    pub cross_track_rmse_away_m: f64,
    /// Cross-track RMSE per lap of the path that follows the circle and goes around
    /// each barrier disc along its boundary (what avoiding the obstacles costs at
    /// least) \[m\].
    pub clearing_path_rmse_m: f64,
    /// The same for this controller's effective barrier discs: radius
    /// `sqrt(ρ_b² + m)` with `m` the mean margin `R − h` its risk added to each
    /// obstacle's barrier over the run (the DR margin; 0 for the vanilla CBF) \[m\].
    pub clearing_path_dr_rmse_m: f64,
    /// Those effective radii, per obstacle \[m\].
    pub effective_radius_m: Vec<f64>,
    /// Laps completed along the circle (unwrapped angle about its centre / 2π, in the
    /// reference's direction).
    pub laps: f64,
    /// Per obstacle: the largest cross-track error while within two barrier radii of it
    /// \[m\] (0 if never near it).
    pub obstacle_deviation_m: Vec<f64>,
    /// Stuck events (speed below the threshold for at least the stuck time).
    pub stuck_events: Vec<StuckEvent>,
    /// Total time stuck \[s\].
    pub stuck_secs: f64,
}

fn is_zero(v: &usize) -> bool {
    *v == 0
}
