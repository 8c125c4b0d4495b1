//! The closed loop in MuJoCo: read the state → sample → filter → write `ctrl` → step
//! the substeps → observe. Physical collisions are MuJoCo contacts. An episode ends
//! at the goal, at timeout, at a collision, or at a non-finite state, and says why.
//!
//! Observers ([`Observer`]) see every step as plain data — the Rerun recorder is one;
//! the loop itself knows nothing of recording.

use std::time::{Duration, Instant};

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use thiserror::Error;

use crate::barrier::{Barrier, NoiseEntry};
use crate::control::QuadcopterTracker;
use crate::filter::{
    FilterConfig, FilterKind, FilterOutput, FilterStatus, Objective, SafetyFilter, SampleSource,
    Sampler, SamplerError, StepDiagnostics,
};
use crate::noise::Noise;
use crate::premise;
use crate::scenario::{QpObjective, Realize, Robot, Scenario, BUILTIN_MODELS};
use crate::sim::{
    parse_spec, place_obstacles, ControlReport, ObstacleSpec, Plant, SharedModel, SimError,
};

/// Errors that stop an episode before it starts.
#[derive(Debug, Error)]
pub enum EpisodeError {
    /// The model could not be loaded or does not fit the scenario.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// The filter configuration is invalid.
    #[error(transparent)]
    Filter(#[from] crate::filter::FilterError),
    /// The scenario and model disagree.
    #[error("{0}")]
    Mismatch(String),
}

pub use crate::outcome::Outcome;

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
}

/// An observer that does nothing.
pub struct NoObserver;
impl Observer for NoObserver {}

/// The premise of the DR guarantee for one obstacle at one step (see
/// [`crate::premise`]): the theorem says `R(x_t) ≤ 0` implies
/// `P_true(h(x_t, w) > 0) ≤ 1 − α` when the world's law is in the ambiguity set.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct PremiseStep {
    /// Exact `W1` between the world's law at this step and the empirical law of the
    /// controller's samples (NaN for noise of dimension ≠ 1: not evaluated).
    pub w1_to_samples: f64,
    /// The world's mass outside the declared support (0 without a support).
    pub mass_outside_support: f64,
    /// Whether the filter's own `R(x_t) ≤ 0` held on those samples.
    pub risk_nonpositive: bool,
    /// `W1 ≤ ε`, no mass outside the support, and `R ≤ 0` (ε = 0 for measures other
    /// than the ball, so the premise then never holds for a continuous law).
    pub holds: bool,
    /// The premise held and `P_true > 1 − α`: the theorem says this cannot happen, so
    /// it is a defect of the implementation.
    pub theorem_violated: bool,
    /// `W1` between the world's law *clamped onto the support* and the samples
    /// (equal to `w1_to_samples` without a support; [`premise::w1_clamped_to_empirical`]).
    pub w1_clamped: f64,
    /// The premise on the support: `w1_clamped ≤ ε` and `R ≤ 0`. It implies the
    /// weaker `P_true ≤ 1 − α + mass_outside_support` (additive noise).
    pub holds_on_support: bool,
    /// `holds_on_support` and `P_true > 1 − α + mass_outside_support`: a defect too.
    pub support_bound_violated: bool,
}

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
    /// 0 by the sampling noise of the measure (README, modelling notes).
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
    /// Mean and largest W1 between the world's law and the controller's samples
    /// over the evaluated obstacle-steps.
    pub mean_w1_to_samples: f64,
    /// See `mean_w1_to_samples`.
    pub max_w1_to_samples: f64,
    /// Largest mass of the world's law outside the declared support.
    pub max_mass_outside_support: f64,
    /// Obstacle-steps measured against realised geometry (`world.realize`).
    pub realised_steps: usize,
    /// Of those, steps where MuJoCo's signed distance from the robot to the
    /// realised obstacle was < 0: physical violations of `h(x_t, w_t) ≤ 0`.
    pub realised_violations: usize,
    /// `Σ_t P_true(x_t)` over the same obstacle-steps: the expected number of
    /// physical violations (per-step realisation: independent Bernoulli trials).
    pub realised_expected: f64,
    /// `Σ_t P_true(1 − P_true)`: their variance.
    pub realised_variance: f64,
    /// Largest true violation probability over the run.
    pub max_p_violation: f64,
    /// Mean (over steps) of the largest per-obstacle true violation probability.
    pub mean_p_violation: f64,
    /// Steps in contact with an obstacle.
    pub collision_steps: usize,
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

pub use crate::stats::quantile;

/// Loads the scenario's model (built-in or file) with its obstacles injected.
pub fn load_model(scn: &Scenario) -> Result<SharedModel, EpisodeError> {
    let (xml, source) = match scn.model.strip_prefix("builtin:") {
        Some(name) => {
            let xml = BUILTIN_MODELS
                .iter()
                .find(|(n, _)| *n == name)
                .map(|(_, t)| (*t).to_owned())
                .ok_or_else(|| {
                    EpisodeError::Mismatch(format!("unknown built-in model `{name}`"))
                })?;
            (xml, format!("builtin:{name}"))
        }
        None => {
            let path = std::path::Path::new(&scn.model);
            let xml = std::fs::read_to_string(path).map_err(|source| SimError::Io {
                path: path.to_path_buf(),
                source,
            })?;
            (xml, path.display().to_string())
        }
    };
    let specs: Vec<ObstacleSpec> = scn
        .obstacles
        .iter()
        .map(|o| {
            let b = o
                .build()
                .map_err(|e| EpisodeError::Mismatch(e.to_string()))?;
            let (c, r) = crate::barrier::disc(b.as_ref()).ok_or_else(|| {
                EpisodeError::Mismatch(format!("obstacle `{}` has no shape", o.name()))
            })?;
            Ok(ObstacleSpec {
                name: o.name().to_owned(),
                centre: c,
                radius_m: r,
            })
        })
        .collect::<Result<_, EpisodeError>>()?;
    let kind = scn.robot;
    let load = |xml: &str| {
        let mut spec = parse_spec(xml, &source)?;
        place_obstacles(&mut spec, &specs, &source)?;
        if scn.world.realize == Realize::Off {
            SharedModel::from_spec(spec, &source, Some(kind))
        } else {
            SharedModel::from_spec_realised(spec, &source, Some(kind))
        }
    };
    let nominal = load(&xml)?;
    if !scn.mismatch.changes_model() {
        return Ok(nominal);
    }
    // The simulated robot departs from the model; the controller keeps `nominal`'s
    // parameters (see `crate::sim::mismatch`).
    let tau = scn.mismatch.rotor_time_constant_secs;
    let actual = if tau > 0.0 {
        load(&crate::sim::mismatch::rotor_filter_xml(&xml, tau, &source)?)?
    } else {
        nominal.clone()
    };
    Ok(actual.with_mismatch(&nominal, &scn.mismatch)?)
}

/// The scenario's barriers, each obstacle inflated by the robot's radius (read from
/// the model), so `h ≤ 0` for the robot's centre means no contact.
pub fn build_barriers(
    scn: &Scenario,
    shared: &SharedModel,
) -> Result<Vec<Box<dyn Barrier>>, EpisodeError> {
    // The diff-drive's barrier is on its look-ahead point, ℓ ahead of the chassis:
    // inflating by ℓ more keeps the chassis itself a robot radius clear.
    let r = shared.robot_radius_m()
        + shared
            .diffdrive_params()
            .map_or(0.0, |p| p.barrier_margin_m());
    scn.obstacles
        .iter()
        .map(|o| {
            o.inflated(r)
                .build()
                .map_err(|e| EpisodeError::Mismatch(e.to_string()))
        })
        .collect()
}

/// Builds the filter of `kind` for the scenario.
pub fn build_filter(
    scn: &Scenario,
    kind: FilterKind,
    shared: &SharedModel,
    seed: u64,
) -> Result<SafetyFilter, EpisodeError> {
    let model = shared.analytic_model()?;
    let barriers = build_barriers(scn, shared)?;
    let objective = match scn.qp.objective {
        QpObjective::Clf => {
            let goal = scn
                .goal
                .as_ref()
                .ok_or_else(|| EpisodeError::Mismatch("clf objective needs a goal".into()))?;
            Objective::Clf {
                goal: goal.state.clone(),
                q_u: scn.qp.q_u.clone(),
                q_delta: scn.qp.q_delta,
                rate: scn.qp.clf_rate,
            }
        }
        QpObjective::MinNorm => Objective::MinNorm,
    };
    let cfg = FilterConfig {
        kind,
        cbf_measurement: scn.filter.cbf_measurement,
        measure: scn.measure(),
        path: scn.filter.path,
        n_samples: scn.filter.n_samples,
        sampling: scn.filter.sampling,
        noise: scn.controller_noise.clone(),
        gains: scn.gains(),
        objective,
        slack_penalty: scn.filter.slack_penalty,
        reuse_solver: scn.filter.reuse_solver,
        qp_solver: scn.filter.qp_solver,
        seed,
    };
    Ok(SafetyFilter::new(cfg, Box::new(model), barriers)?)
}

/// Exact true violation probability `P_true(h(x, w) > 0)` of one barrier under the
/// true noise law `truth` (components of a multi-dimensional `w` i.i.d.).
///
/// * [`NoiseEntry::Additive`] `h₀ + w`: `P(w > −h₀)`, the survival function.
/// * [`NoiseEntry::Scaled`] `h₀ + σξ`: `P(ξ > −h₀/σ)` (σ > 0), else the indicator.
/// * [`NoiseEntry::UncertainCentre`] `h = ρ² − ‖p − (c + w)‖²`, `w ∈ ℝ²` (or a
///   [`NoiseEntry::General`] barrier recognised as that formula by checking `h`,
///   with `(c, ρ)` from its [`Shape::disc`](crate::barrier::Shape::disc), at four
///   probe values of `w`): `P(‖d − w‖ < ρ)`, `d = p − c`, by [`Noise::disc_probability`] — exact
///   non-central χ² series for Gaussian noise, adaptive Gauss–Legendre quadrature
///   (absolute error ≤ 1e-12) for every other law. No Monte Carlo.
/// * any other `General` barrier (none is built in): a Monte-Carlo estimate over
///   `mc` (`noise_dim`-sized rows of true-noise draws); when `mc` holds no full row,
///   over 2000 rows drawn here from `truth` with a fixed seed.
pub fn violation_probability(b: &dyn Barrier, x: &[f64], truth: &Noise, mc: &[f64]) -> f64 {
    let h0 = b.value(x, &[0.0, 0.0]);
    match b.noise_entry(x) {
        // h₀ + w > 0  ⇔  w > −h₀
        NoiseEntry::Additive => truth.sf(-h0),
        // h₀ + σ ξ > 0  ⇔  ξ > −h₀/σ  (σ > 0)
        NoiseEntry::Scaled { sigma, .. } if sigma > 0.0 => truth.sf(-h0 / sigma),
        NoiseEntry::Scaled { .. } => (h0 > 0.0) as u8 as f64,
        NoiseEntry::UncertainCentre {
            centre,
            radius,
            position: [i, j],
        } => truth.disc_probability([x[i] - centre[0], x[j] - centre[1]], radius),
        NoiseEntry::General => {
            let (c, rho) = crate::barrier::disc(b).unwrap_or(([0.0; 2], f64::NAN));
            let d = [x[0] - c[0], x[1] - c[1]];
            let disc = |w: &[f64; 2]| rho * rho - (d[0] - w[0]).powi(2) - (d[1] - w[1]).powi(2);
            let probes = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [-0.7, 0.3]];
            let is_centre = b.noise_dim() == 2
                && probes.iter().all(|w| {
                    let (v, m) = (b.value(x, w), disc(w));
                    (v - m).abs() <= 1e-9 * (1.0 + m.abs())
                });
            if is_centre {
                // h > 0  ⇔  ‖d − w‖ < ρ
                return truth.disc_probability(d, rho);
            }
            let dim = b.noise_dim().max(1);
            let own: Vec<f64>;
            let draws = if mc.len() >= dim {
                mc
            } else {
                let mut rng = ChaCha8Rng::seed_from_u64(0x5eed_7e57);
                own = (0..2000 * dim).map(|_| truth.sample(&mut rng)).collect();
                &own
            };
            let n = draws.len() / dim;
            let hits = draws
                .chunks_exact(dim)
                .filter(|w| b.value(x, w) > 0.0)
                .count();
            hits as f64 / n.max(1) as f64
        }
    }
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

/// Accumulates [`PathMetrics`] step by step.
struct PathMeter {
    reference: crate::control::CircularReference,
    discs: Vec<([f64; 2], f64)>,
    spec: crate::control::PathFollowingSpec,
    sq: f64,
    n: usize,
    sq_away: f64,
    n_away: usize,
    angle0: f64,
    angle: f64,
    deviation: Vec<f64>,
    slow_since: Option<f64>,
    events: Vec<StuckEvent>,
    margin_sum: Vec<f64>,
    margin_n: usize,
    /// `(t, unwrapped angle)` over the last progress window.
    history: std::collections::VecDeque<(f64, f64)>,
}

impl PathMeter {
    fn new(
        reference: crate::control::CircularReference,
        barriers: &[Box<dyn Barrier>],
        spec: crate::control::PathFollowingSpec,
        p0: [f64; 2],
    ) -> Self {
        let c = reference.centre;
        let a0 = (p0[1] - c[1]).atan2(p0[0] - c[0]);
        Self {
            reference,
            discs: barriers
                .iter()
                .map(|b| crate::barrier::disc(b.as_ref()).unwrap_or(([f64::NAN; 2], 0.0)))
                .collect(),
            spec,
            sq: 0.0,
            n: 0,
            sq_away: 0.0,
            n_away: 0,
            angle0: a0,
            angle: a0,
            deviation: vec![0.0; barriers.len()],
            slow_since: None,
            events: Vec::new(),
            margin_sum: vec![0.0; barriers.len()],
            margin_n: 0,
            history: std::collections::VecDeque::new(),
        }
    }

    /// The margin `R − h` the filter's risk put on each barrier this step.
    fn observe_margins(&mut self, obstacles: &[crate::filter::ObstacleDiagnostics]) {
        if obstacles.len() != self.margin_sum.len() {
            return;
        }
        for (m, o) in self.margin_sum.iter_mut().zip(obstacles) {
            *m += o.risk - o.h;
        }
        self.margin_n += 1;
    }

    fn observe(&mut self, t: f64, p: [f64; 2], speed: f64) {
        let e = crate::control::path::cross_track(&self.reference, p);
        self.sq += e * e;
        self.n += 1;
        let mut away = true;
        for (j, (c, rho)) in self.discs.iter().enumerate() {
            if (p[0] - c[0]).hypot(p[1] - c[1]) <= 2.0 * rho {
                away = false;
                self.deviation[j] = self.deviation[j].max(e);
            }
        }
        if away {
            self.sq_away += e * e;
            self.n_away += 1;
        }
        let c = self.reference.centre;
        self.angle =
            crate::control::path::unwrap_near((p[1] - c[1]).atan2(p[0] - c[0]), self.angle);
        // Evaluated every step: it keeps the window's history.
        let stalled = self.progress_stalled(t);
        if speed < self.spec.stuck_speed_mps || stalled {
            let since = *self.slow_since.get_or_insert(t);
            let d = t - since;
            match self.events.last_mut() {
                Some(ev) if ev.start_secs == since => ev.duration_secs = d,
                _ if d >= self.spec.stuck_secs => self.events.push(StuckEvent {
                    start_secs: since,
                    duration_secs: d,
                }),
                _ => {}
            }
        } else {
            self.slow_since = None;
        }
    }

    /// Whether the arc length travelled along the circle over the last full progress
    /// window is below the progress threshold (false until a window has elapsed).
    fn progress_stalled(&mut self, t: f64) -> bool {
        let w = self.spec.stuck_window_secs;
        if w <= 0.0 {
            return false;
        }
        self.history.push_back((t, self.angle));
        // Keep the newest sample at least a window old as the front.
        while self.history.len() > 1 && self.history[1].0 <= t - w + 1e-9 {
            self.history.pop_front();
        }
        match self.history.front() {
            Some(&(t0, a0)) if t0 <= t - w + 1e-9 => {
                let arc = (self.angle - a0) * self.reference.omega.signum() * self.reference.radius;
                arc < self.spec.stuck_progress_m
            }
            _ => false,
        }
    }

    /// The start of the stuck event under way, if the robot is stuck now.
    fn stuck_since(&self) -> Option<f64> {
        let since = self.slow_since?;
        self.events
            .last()
            .filter(|e| e.start_secs == since)
            .map(|e| e.start_secs)
    }

    fn finish(self) -> PathMetrics {
        let rmse = |sq: f64, n: usize| {
            if n > 0 {
                (sq / n as f64).sqrt()
            } else {
                f64::NAN
            }
        };
        let effective: Vec<([f64; 2], f64)> = self
            .discs
            .iter()
            .zip(&self.margin_sum)
            .map(|(&(c, rho), &m)| {
                let m = if self.margin_n > 0 {
                    m / self.margin_n as f64
                } else {
                    0.0
                };
                (c, (rho * rho + m).max(0.0).sqrt())
            })
            .collect();
        PathMetrics {
            clearing_path_dr_rmse_m: crate::control::path::clearing_path_rmse(
                &self.reference,
                &effective,
            ),
            effective_radius_m: effective.iter().map(|d| d.1).collect(),
            cross_track_rmse_m: rmse(self.sq, self.n),
            cross_track_rmse_away_m: rmse(self.sq_away, self.n_away),
            clearing_path_rmse_m: crate::control::path::clearing_path_rmse(
                &self.reference,
                &self.discs,
            ),
            laps: (self.angle - self.angle0) * self.reference.omega.signum()
                / std::f64::consts::TAU,
            obstacle_deviation_m: self.deviation,
            stuck_secs: self.events.iter().fold(0.0, |t, e| t + e.duration_secs),
            stuck_events: self.events,
        }
    }
}

/// What the controller reads of the state: the truth plus independent zero-mean
/// Gaussian errors of the given standard deviations per component (the
/// `mismatch.state_noise_std` knob), seeded.
#[derive(Debug, Clone)]
pub struct StateEstimate {
    std: Vec<f64>,
    rng: ChaCha8Rng,
    buf: Vec<f64>,
}

impl StateEstimate {
    /// Errors of standard deviations `std` (empty: the exact state), stream `seed`.
    pub fn new(std: Vec<f64>, seed: u64) -> Self {
        Self {
            std,
            rng: ChaCha8Rng::seed_from_u64(seed ^ 0x57a7_e5e7),
            buf: Vec::new(),
        }
    }

    /// The estimate of the true state `x` (`x` itself without noise; no allocation).
    pub fn observe<'a>(&'a mut self, x: &'a [f64]) -> &'a [f64] {
        if self.std.is_empty() {
            return x;
        }
        use rand_distr::Distribution;
        self.buf.clear();
        for (v, &s) in x.iter().zip(&self.std) {
            let z: f64 = rand_distr::StandardNormal.sample(&mut self.rng);
            self.buf.push(v + s * z);
        }
        &self.buf
    }
}

/// The controller's samples when they do not come from its own model: fresh draws
/// from the world's law (`true`), or the last N observed noise values (`window`).
struct SampleFeed {
    /// Per obstacle: `N × noise_dim` buffer handed to the filter.
    sets: Vec<Vec<f64>>,
    /// Per obstacle: observed noise values, newest last, at most `N × noise_dim`.
    window: Vec<std::collections::VecDeque<f64>>,
    dims: Vec<usize>,
    /// Window length in values, `N × noise_dim`.
    caps: Vec<usize>,
    /// This step's realised noise per obstacle (`noise_dim` values).
    current: Vec<Vec<f64>>,
    nominal: Noise,
    /// Draws for `true` and the window's warm-up.
    data_rng: ChaCha8Rng,
    /// The world's realised noise, one value per noise dimension and step.
    world_rng: ChaCha8Rng,
}

impl SampleFeed {
    fn new(scn: &Scenario, filter: &SafetyFilter, seed: u64) -> Self {
        let n = scn.filter.n_samples;
        let dims: Vec<usize> = filter.barriers().iter().map(|b| b.noise_dim()).collect();
        Self {
            sets: dims.iter().map(|d| vec![0.0; n * d]).collect(),
            window: dims
                .iter()
                .map(|d| std::collections::VecDeque::with_capacity(n * d))
                .collect(),
            caps: dims.iter().map(|d| n * d).collect(),
            current: dims.iter().map(|d| vec![0.0; *d]).collect(),
            dims,
            nominal: scn.controller_noise.clone(),
            data_rng: ChaCha8Rng::seed_from_u64(seed ^ 0xda7a_5eed),
            world_rng: ChaCha8Rng::seed_from_u64(seed ^ 0x3041_d0e5),
        }
    }

    /// The sample sets for this step.
    fn samples(&mut self, source: SampleSource, world: &Noise) -> &[Vec<f64>] {
        for (j, set) in self.sets.iter_mut().enumerate() {
            match source {
                SampleSource::True => world.fill(&mut self.data_rng, set),
                SampleSource::Window | SampleSource::Nominal => {
                    // Observed values first; the rest (warm-up) from the nominal model.
                    let seen = self.window[j].len().min(set.len());
                    for (dst, src) in set.iter_mut().zip(self.window[j].iter()) {
                        *dst = *src;
                    }
                    self.nominal.fill(&mut self.data_rng, &mut set[seen..]);
                }
            }
        }
        &self.sets
    }

    /// The world realises this step's noise `w_t` (one value per noise dimension
    /// and obstacle) from its law.
    fn realise(&mut self, world: &Noise) {
        for (j, cur) in self.current.iter_mut().enumerate() {
            cur.clear();
            for _ in 0..self.dims[j] {
                cur.push(world.sample(&mut self.world_rng));
            }
        }
    }

    /// The robot observes this step's realised noise; the window keeps the last N.
    fn observe(&mut self) {
        for (j, win) in self.window.iter_mut().enumerate() {
            let cap = self.caps[j];
            for &w in &self.current[j] {
                if win.len() >= cap {
                    win.pop_front();
                }
                win.push_back(w);
            }
        }
    }
}

/// Copies `src` into `dst` (reusing its capacity); true, for the "some nominal" flag.
fn copy_into(dst: &mut Vec<f64>, src: &[f64]) -> bool {
    dst.clear();
    dst.extend_from_slice(src);
    true
}

/// The episode's per-obstacle sample sets handed to the filter as a [`Sampler`],
/// so that the step can write into the episode's buffers (`step_with_sampler_into`
/// takes the same copy-check-clamp path as `step_with_samples`).
struct GivenSets<'a>(&'a [Vec<f64>]);

impl Sampler for GivenSets<'_> {
    fn fill(&mut self, obstacle: usize, dim: usize, out: &mut [f64]) -> Result<(), SamplerError> {
        match self.0.get(obstacle) {
            Some(set) if set.len() == out.len() => {
                out.copy_from_slice(set);
                Ok(())
            }
            // The feed sizes every set N × noise_dim; a mismatch is a bug upstream.
            Some(set) => Err(SamplerError::Dimension {
                got: set.len(),
                dim,
            }),
            None => Err(SamplerError::Empty),
        }
    }
}

/// Sets each obstacle's realised twin in MuJoCo from this step's noise `w_t` and
/// returns MuJoCo's signed distance from the robot to it (`None` for noise without
/// a fixed shape: the noisy rim's scale depends on the state).
///
/// Additive noise `h = ρ_b² − ‖p − c‖² + w`: the unsafe set is the disc of radius
/// `sqrt(ρ_b² + w)` around c (empty when `ρ_b² + w ≤ 0`); the uncertain centre
/// moves the disc to `c + w`.
fn realise_and_measure(
    plant: &mut Plant,
    barriers: &[Box<dyn Barrier>],
    x: &[f64],
    current: &[Vec<f64>],
    out: &mut Vec<Option<f64>>,
) -> Result<(), SimError> {
    out.clear();
    for (j, b) in barriers.iter().enumerate() {
        let w = &current[j];
        let shaped = match (b.noise_entry(x), b.noise_dim()) {
            (NoiseEntry::Additive, 1) => {
                plant.set_realised_additive(j, w[0])?;
                true
            }
            (NoiseEntry::UncertainCentre { .. } | NoiseEntry::General, 2) => {
                plant.set_realised_centre_shift(j, [w[0], w[1]])?;
                true
            }
            _ => false,
        };
        out.push(if shaped {
            Some(plant.realised_distance(j)?)
        } else {
            None
        });
    }
    Ok(())
}

/// The ambiguity set the premise of the guarantee is checked against: the W1
/// radius ε (0 for measures without a ball) and the declared support, if any.
pub fn premise_ball(scn: &Scenario) -> (f64, Option<(f64, f64)>) {
    match scn.measure() {
        crate::risk::Measure::WassersteinBall {
            epsilon, support, ..
        } => (epsilon, support.map(|s| (s.lo, s.hi))),
        crate::risk::Measure::WassersteinPenalty { support, .. }
        | crate::risk::Measure::PaperCase2 { support, .. } => (0.0, Some((support.lo, support.hi))),
        _ => (0.0, None),
    }
}

/// Where the control steps' time went, summed over the steps of the episodes run
/// with [`run_episode_budgeted`].
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct StepBudget {
    /// Control steps timed.
    pub steps: u64,
    /// MuJoCo: the control write and the substeps.
    #[serde(serialize_with = "ser_dur_us")]
    pub physics: Duration,
    /// The filter drawing (or taking) its samples.
    #[serde(serialize_with = "ser_dur_us")]
    pub sampling: Duration,
    /// Risk estimates and barrier rows, gradients excluded.
    #[serde(serialize_with = "ser_dur_us")]
    pub risk: Duration,
    /// Risk gradients `Σ π_m ∇h_m` (and support terms).
    #[serde(serialize_with = "ser_dur_us")]
    pub gradient: Duration,
    /// The QP(s).
    #[serde(serialize_with = "ser_dur_us")]
    pub qp: Duration,
    /// The rest of the filter step (model terms, nominal, diagnostics).
    #[serde(serialize_with = "ser_dur_us")]
    pub filter_other: Duration,
    /// Per-step metrics: P_true, clearance, the premise (W1 to the samples).
    #[serde(serialize_with = "ser_dur_us")]
    pub metrics: Duration,
    /// Observers' `on_step`.
    #[serde(serialize_with = "ser_dur_us")]
    pub observers: Duration,
    /// Everything else in the loop (state read, goal check, world noise).
    #[serde(serialize_with = "ser_dur_us")]
    pub other: Duration,
}

fn ser_dur_us<S: serde::Serializer>(d: &Duration, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_f64(d.as_secs_f64() * 1e6)
}

impl StepBudget {
    /// The filter step: sampling + risk + gradient + QP + the rest of the step.
    pub fn filter(&self) -> Duration {
        self.sampling + self.risk + self.gradient + self.qp + self.filter_other
    }

    /// The whole loop.
    pub fn total(&self) -> Duration {
        self.filter() + self.physics + self.metrics + self.observers + self.other
    }
}

/// Runs one episode of `kind` on a fresh plant.
pub fn run_episode(
    scn: &Scenario,
    kind: FilterKind,
    label: &str,
    shared: &SharedModel,
    observer: &mut dyn Observer,
) -> Result<EpisodeSummary, EpisodeError> {
    run_episode_inner(scn, kind, label, shared, observer, None)
}

/// [`run_episode`] that also adds each control step's phase times to `budget`
/// (a few clock reads per step; the results are the same).
pub fn run_episode_budgeted(
    scn: &Scenario,
    kind: FilterKind,
    label: &str,
    shared: &SharedModel,
    observer: &mut dyn Observer,
    budget: &mut StepBudget,
) -> Result<EpisodeSummary, EpisodeError> {
    run_episode_inner(scn, kind, label, shared, observer, Some(budget))
}

fn run_episode_inner(
    scn: &Scenario,
    kind: FilterKind,
    label: &str,
    shared: &SharedModel,
    observer: &mut dyn Observer,
    mut budget: Option<&mut StepBudget>,
) -> Result<EpisodeSummary, EpisodeError> {
    let clock = |on: bool| on.then(Instant::now);
    let lap = |from: Option<Instant>| from.map_or(Duration::ZERO, |t| t.elapsed());
    let timed = budget.is_some();
    let seed = scn.seed;
    let mut filter = build_filter(scn, kind, shared, seed)?;
    let mut plant = shared.spawn()?;
    plant.set_control_delay(scn.mismatch.control_delay_steps as usize);
    plant.reset(&scn.start_state())?;
    // State-estimate noise (mismatch): what the controller reads; metrics use the truth.
    let mut estimate = StateEstimate::new(scn.mismatch.state_noise_std.clone(), seed);
    let substeps = shared.substeps_for(scn.control_dt_secs)?;
    let dt = scn.control_dt_secs;
    let alpha = match scn.measure() {
        crate::risk::Measure::Mean | crate::risk::Measure::Worst => scn.filter.alpha,
        _ => scn.filter.alpha,
    };
    let tracker = match scn.robot {
        Robot::PlanarQuadcopter => {
            let p = shared.quadcopter_params()?;
            let reference = scn
                .reference
                .ok_or_else(|| EpisodeError::Mismatch("quadcopter needs a reference".into()))?;
            Some(QuadcopterTracker {
                reference,
                gains: scn.tracker.unwrap_or_default(),
                params: p,
            })
        }
        Robot::Unicycle | Robot::DiffDrive => None,
    };
    // Path following: the quadcopter's nominal tracks the circle by progress, not time.
    let mut follower = match (&tracker, &scn.path_following) {
        (Some(tr), Some(pf)) => {
            let x0 = plant.state();
            Some(crate::control::CircleFollower::new(
                *tr,
                pf.max_lead_rad,
                pf.max_error_m,
                scn.control_dt_secs,
                [x0[0], x0[1]],
            ))
        }
        _ => None,
    };
    let mut path_meter = scn.reference.map(|r| {
        let x0 = plant.state();
        PathMeter::new(
            r,
            filter.barriers(),
            scn.path_following.unwrap_or_default(),
            [x0[0], x0[1]],
        )
    });
    // The diff-drive's min-norm nominal: go to the goal with its look-ahead point.
    let goto = match (scn.robot, scn.qp.objective, &scn.goal) {
        (Robot::DiffDrive, QpObjective::MinNorm, Some(goal)) => {
            Some(crate::control::LookAheadGoToGoal {
                goal: [goal.state[0], goal.state[1]],
                gain: 1.0,
                params: shared.diffdrive_params()?,
            })
        }
        _ => None,
    };

    observer.on_start(label, &plant);
    let n_steps = scn.n_steps();
    let mut latencies: Vec<f64> = Vec::with_capacity(n_steps);
    let mut out = FilterOutput::default();
    let mut ctrl = ControlReport::default();
    let mut u_nom_buf: Vec<f64> = Vec::new();
    let mut summary = EpisodeSummary {
        scenario: scn.name.clone(),
        controller: label.to_owned(),
        seed,
        outcome: Outcome::Timeout,
        reason: format!("ran the full {} s", scn.duration_secs),
        steps: 0,
        sim_time_secs: 0.0,
        min_clearance_m: f64::INFINITY,
        steps_violating: 0,
        risk_positive_steps: 0,
        max_risk: f64::NEG_INFINITY,
        samples: scn.filter.samples,
        premise_held: 0,
        premise_failed: 0,
        theorem_violations: 0,
        first_theorem_violation: None,
        premise_on_support_held: 0,
        support_bound_violations: 0,
        violations_outside_premise: 0,
        mean_w1_to_samples: 0.0,
        max_w1_to_samples: 0.0,
        max_mass_outside_support: 0.0,
        realised_steps: 0,
        realised_violations: 0,
        realised_expected: 0.0,
        realised_variance: 0.0,
        max_p_violation: 0.0,
        mean_p_violation: 0.0,
        collision_steps: 0,
        time_to_goal_secs: None,
        tracking_rmse_m: None,
        path: None,
        path_length_m: 0.0,
        control_effort: 0.0,
        relaxed_steps: 0,
        fallback_steps: 0,
        saturated_steps: 0,
        latency_p50_us: f64::NAN,
        latency_p99_us: f64::NAN,
        shift_w1: scn.shift_w1(),
        alpha,
    };
    let mut sq_track = 0.0;
    let mut prev_pos: Option<[f64; 2]> = None;
    let n_obs = filter.barriers().len();
    let mut p_true = vec![0.0; n_obs];
    let mut clearance = vec![0.0; n_obs];
    let mut premises = vec![PremiseStep::default(); n_obs];
    let (epsilon, support) = premise_ball(scn);
    let mut sources = SampleFeed::new(scn, &filter, seed);
    let realize = scn.world.realize;
    if realize != Realize::Off {
        plant.enable_realised_obstacles()?;
    }
    // Per obstacle: MuJoCo's signed distance from the robot to the realised
    // obstacle this step (`None` where the noise has no fixed shape to realise).
    let mut realised_distance: Vec<Option<f64>> = vec![None; n_obs];
    let (mut w1_sum, mut w1_count) = (0.0, 0usize);
    let mut w1calc = premise::W1ToSamples::new();
    let mut x = vec![0.0; plant.kind().state_dim()];
    // World-law constants of the per-step premise, recomputed only when the law
    // changes (at a shift).
    let mut outside_cache: Option<(Noise, f64)> = None;
    for step in 0..n_steps {
        let t_step = clock(timed);
        let t = plant.time_secs();
        plant.state_into(&mut x);
        if x.iter().any(|v| !v.is_finite()) {
            summary.outcome = Outcome::Failed;
            summary.reason = format!("non-finite state at t = {t:.3} s");
            break;
        }
        let pos = [x[0], x[1]];
        if let Some(p) = prev_pos {
            summary.path_length_m += ((pos[0] - p[0]).powi(2) + (pos[1] - p[1]).powi(2)).sqrt();
        }
        prev_pos = Some(pos);
        // Goal check before acting.
        if let Some(goal) = &scn.goal {
            let d = ((pos[0] - goal.state[0]).powi(2) + (pos[1] - goal.state[1]).powi(2)).sqrt();
            if d < goal.tolerance_m {
                summary.outcome = Outcome::Goal;
                summary.reason = format!("within {} m of the goal", goal.tolerance_m);
                summary.time_to_goal_secs = Some(t);
                break;
            }
        }
        let x_obs = estimate.observe(&x);
        // The nominal input into a buffer kept across steps (no per-step allocation).
        let has_nom = match follower.as_mut() {
            Some(f) => copy_into(&mut u_nom_buf, &f.control(x_obs)),
            None => match (&tracker, &goto) {
                (Some(tr), _) => copy_into(&mut u_nom_buf, &tr.control(t, x_obs)),
                (None, Some(g)) => copy_into(&mut u_nom_buf, &g.control(x_obs)),
                (None, None) => false,
            },
        };
        let u_nom = has_nom.then_some(&u_nom_buf[..]);
        if let Some(m) = path_meter.as_mut() {
            let v = plant.joint_velocity();
            m.observe(t, pos, v[0].hypot(v[1]));
        }
        if let Some(tr) = &tracker {
            let (r, _, _) = tr.reference.at(t);
            sq_track += (pos[0] - r[0]).powi(2) + (pos[1] - r[1]).powi(2);
        }
        let world = scn.world_noise_at(t);
        // The world's noise of this step: drawn per step, or once per episode.
        let fresh = match realize {
            Realize::PerStep => true,
            Realize::PerEpisode => step == 0,
            Realize::Off => scn.filter.samples == SampleSource::Window,
        };
        if fresh {
            sources.realise(world);
        }
        if realize != Realize::Off {
            match realise_and_measure(
                &mut plant,
                filter.barriers(),
                &x,
                &sources.current,
                &mut realised_distance,
            ) {
                Ok(()) => {}
                Err(e) => {
                    summary.outcome = Outcome::Failed;
                    summary.reason = format!("realised obstacles: {e}");
                    break;
                }
            }
        }
        let t_filter = clock(timed);
        // Into the episode's output buffers: the filter allocates nothing per step.
        let stepped = match scn.filter.samples {
            SampleSource::Nominal => filter.step_into(t, x_obs, u_nom, &mut out),
            source => {
                let mut given = GivenSets(sources.samples(source, world));
                filter.step_with_sampler_into(t, x_obs, u_nom, &mut given, &mut out)
            }
        };
        if scn.filter.samples == SampleSource::Window {
            sources.observe();
        }
        match stepped {
            Ok(()) => {}
            Err(e) => {
                summary.outcome = Outcome::Failed;
                summary.reason = format!("filter: {e}");
                break;
            }
        };
        let filter_time = lap(t_filter);
        let t_metrics = clock(timed);
        latencies.push((out.diagnostics.risk_time + out.diagnostics.qp_time).as_secs_f64() * 1e6);
        let risk_max = out
            .diagnostics
            .obstacles
            .iter()
            .map(|o| o.risk)
            .fold(f64::NEG_INFINITY, f64::max);
        summary.max_risk = summary.max_risk.max(risk_max);
        // The margin the filter itself puts on the barriers (the vanilla CBF and the
        // bare nominal use none; `risk` is reported for every filter).
        if let (Some(m), false) = (
            path_meter.as_mut(),
            matches!(kind, FilterKind::Cbf | FilterKind::None),
        ) {
            m.observe_margins(&out.diagnostics.obstacles);
        }
        if risk_max > 0.0 {
            summary.risk_positive_steps += 1;
        }
        for (j, b) in filter.barriers().iter().enumerate() {
            p_true[j] = violation_probability(b.as_ref(), &x, world, &[]);
            clearance[j] = crate::barrier::clearance(b.as_ref(), &x);
            summary.min_clearance_m = summary.min_clearance_m.min(clearance[j]);
            let pr = &mut premises[j];
            pr.w1_to_samples = if b.noise_dim() == 1 {
                w1calc.w1(world, filter.samples(j))
            } else {
                f64::NAN
            };
            pr.mass_outside_support = match support {
                None => 0.0,
                Some((lo, hi)) => match &outside_cache {
                    Some((law, m)) if law == world => *m,
                    _ => {
                        let m = premise::mass_outside(world, lo, hi);
                        outside_cache = Some((world.clone(), m));
                        m
                    }
                },
            };
            pr.w1_clamped = match support {
                Some(s) if b.noise_dim() == 1 => w1calc.clamped_from(pr.w1_to_samples, world, s),
                _ => pr.w1_to_samples,
            };
            pr.risk_nonpositive = out.diagnostics.obstacles[j].risk <= 0.0;
            pr.holds = pr.w1_to_samples <= epsilon
                && pr.mass_outside_support == 0.0
                && pr.risk_nonpositive;
            // The adversarial laws reach P_true = 1 − α exactly at the boundary; a
            // rounding-level excess is not a defect.
            let exceeds = p_true[j] > 1.0 - alpha + 1e-9;
            pr.theorem_violated = pr.holds && exceeds;
            pr.holds_on_support = pr.w1_clamped <= epsilon && pr.risk_nonpositive;
            pr.support_bound_violated = pr.holds_on_support
                && matches!(b.noise_entry(&x), NoiseEntry::Additive)
                && p_true[j] > 1.0 - alpha + pr.mass_outside_support + 1e-12;
            summary.premise_on_support_held += pr.holds_on_support as usize;
            summary.support_bound_violations += pr.support_bound_violated as usize;
            if let Some(Some(d)) = realised_distance.get(j) {
                summary.realised_steps += 1;
                summary.realised_violations += usize::from(*d < 0.0);
                summary.realised_expected += p_true[j];
                summary.realised_variance += p_true[j] * (1.0 - p_true[j]);
            }
            if pr.w1_to_samples.is_finite() {
                w1_sum += pr.w1_to_samples;
                w1_count += 1;
                summary.max_w1_to_samples = summary.max_w1_to_samples.max(pr.w1_to_samples);
            }
            summary.max_mass_outside_support = summary
                .max_mass_outside_support
                .max(pr.mass_outside_support);
            if pr.holds {
                summary.premise_held += 1;
            } else {
                summary.premise_failed += 1;
                if exceeds {
                    summary.violations_outside_premise += 1;
                }
            }
            if pr.theorem_violated {
                summary.theorem_violations += 1;
                if summary.first_theorem_violation.is_none() {
                    summary.first_theorem_violation = Some(format!(
                        "step {step} (t = {t:.3} s), obstacle `{}`: P_true = {:.6} > 1 − α = {:.6} with W1 = {:.6} ≤ ε = {epsilon}, R = {:.6} ≤ 0",
                        b.name(),
                        p_true[j],
                        1.0 - alpha,
                        pr.w1_to_samples,
                        out.diagnostics.obstacles[j].risk
                    ));
                }
            }
        }
        let pmax = p_true.iter().copied().fold(0.0, f64::max);
        summary.max_p_violation = summary.max_p_violation.max(pmax);
        summary.mean_p_violation += pmax;
        if pmax > 1.0 - alpha {
            summary.steps_violating += 1;
        }
        summary.control_effort += out.u.iter().map(|v| v * v).sum::<f64>() * dt;
        let metrics_time = lap(t_metrics);
        let t_physics = clock(timed);
        // Disturbances.
        let gust = scn
            .gusts
            .iter()
            .find(|g| t >= g.start_secs && t < g.start_secs + g.duration_secs);
        let gust_result = match gust {
            Some(g) => plant.set_planar_wrench(g.force, g.torque),
            None => {
                plant.clear_external_wrench();
                Ok(())
            }
        };
        let stepped = gust_result.and_then(|_| plant.advance_into(&out.u, substeps, &mut ctrl));
        let physics_time = lap(t_physics);
        let rep = match stepped {
            Ok(v) => v,
            Err(e) => {
                summary.outcome = Outcome::Failed;
                summary.reason = format!("simulation: {e}");
                summary.steps = step + 1;
                break;
            }
        };
        if ctrl.saturated {
            summary.saturated_steps += 1;
        }
        let contacts: Vec<String> = rep
            .contacts
            .iter()
            .map(|c| c.obstacle_name.clone())
            .collect();
        summary.steps = step + 1;
        summary.sim_time_secs = rep.time_secs;
        let t_observers = clock(timed);
        observer.on_step(&StepView {
            controller: label,
            step,
            time_secs: t,
            state: &x,
            diag: &out.diagnostics,
            p_true: &p_true,
            clearance: &clearance,
            premise: &premises,
            saturated: ctrl.saturated,
            contacts: &contacts,
            plant: &plant,
            stuck_since: path_meter.as_ref().and_then(PathMeter::stuck_since),
        });
        if let Some(b) = budget.as_deref_mut() {
            let d = &out.diagnostics;
            let observers = lap(t_observers);
            let grad = d.gradient_time.min(d.risk_time);
            let inner = d.sample_time + d.risk_time + d.qp_time;
            b.steps += 1;
            b.physics += physics_time;
            b.sampling += d.sample_time;
            b.risk += d.risk_time - grad;
            b.gradient += grad;
            b.qp += d.qp_time;
            b.filter_other += filter_time.saturating_sub(inner);
            b.metrics += metrics_time;
            b.observers += observers;
            b.other +=
                lap(t_step).saturating_sub(filter_time + metrics_time + physics_time + observers);
        }
        if !contacts.is_empty() {
            summary.collision_steps += 1;
            summary.outcome = Outcome::Collision;
            summary.reason = format!(
                "contact with {} at t = {:.3} s",
                contacts.join(", "),
                rep.time_secs
            );
            break;
        }
    }
    let (relaxed, fallback) = filter.counts();
    summary.relaxed_steps = relaxed;
    summary.fallback_steps = fallback;
    if summary.steps > 0 {
        summary.mean_p_violation /= latencies.len().max(1) as f64;
    }
    summary.path = path_meter.map(PathMeter::finish);
    if tracker.is_some() && !latencies.is_empty() {
        summary.tracking_rmse_m = Some((sq_track / latencies.len() as f64).sqrt());
    }
    latencies.sort_by(f64::total_cmp);
    summary.latency_p50_us = quantile(&latencies, 0.5);
    summary.latency_p99_us = quantile(&latencies, 0.99);
    summary.mean_w1_to_samples = if w1_count > 0 {
        w1_sum / w1_count as f64
    } else {
        f64::NAN
    };
    if !summary.max_risk.is_finite() {
        summary.max_risk = f64::NAN;
    }
    if !summary.min_clearance_m.is_finite() {
        summary.min_clearance_m = f64::NAN;
    }
    observer.on_end(label, &summary);
    Ok(summary)
}

/// Whether a filter status is the hard QP's optimum.
pub fn is_optimal(s: &Option<FilterStatus>) -> bool {
    matches!(s, Some(FilterStatus::Optimal))
}

/// Filter latency of a step (risk + QP).
pub fn latency(d: &StepDiagnostics) -> Duration {
    d.risk_time + d.qp_time
}

#[cfg(feature = "rerun")]
pub mod recording;

#[cfg(test)]
mod stuck_tests {
    use super::*;

    fn meter() -> PathMeter {
        let reference = crate::control::CircularReference {
            centre: [0.0, 2.0],
            radius: 1.5,
            omega: 0.5,
            phase: 0.0,
        };
        PathMeter::new(
            reference,
            &[],
            crate::control::PathFollowingSpec::default(),
            [1.5, 2.0],
        )
    }

    /// A craft hovering at one spot on the circle with a speed that jitters between
    /// 0.04 and 0.2 m/s (above the 0.05 m/s threshold most of the time): the speed
    /// criterion alone never holds for 1 s, the net progress over the 2 s window is nil,
    /// so one event is reported; the same speeds with the craft moving along the circle
    /// at 0.75 m/s report none.
    #[test]
    fn a_craft_jittering_in_place_is_stuck_by_its_net_progress() {
        let dt = 0.01;
        let mut hover = meter();
        let mut moving = meter();
        for k in 0..600 {
            let t = k as f64 * dt;
            let jitter = if k % 3 == 0 { 0.04 } else { 0.2 };
            // A 1 cm wobble about (1.5, 2.0).
            let p = [1.5 + 0.01 * (7.0 * t).sin(), 2.0 + 0.01 * (5.0 * t).cos()];
            hover.observe(t, p, jitter);
            let a = 0.5 * t;
            moving.observe(t, [1.5 * a.cos(), 2.0 + 1.5 * a.sin()], jitter);
        }
        let h = hover.finish();
        assert_eq!(h.stuck_events.len(), 1, "{:?}", h.stuck_events);
        // The window fills at t = 2 s; the stall is reported from then on.
        let e = h.stuck_events[0];
        assert!((e.start_secs - 2.0).abs() < 0.02, "{e:?}");
        assert!(e.duration_secs > 3.9, "{e:?}");
        assert!(moving.finish().stuck_events.is_empty());
        // With the progress criterion off, the hover goes unreported (the gap).
        let mut off = meter();
        off.spec.stuck_window_secs = 0.0;
        for k in 0..600 {
            let t = k as f64 * dt;
            let jitter = if k % 3 == 0 { 0.04 } else { 0.2 };
            off.observe(t, [1.5, 2.0], jitter);
        }
        assert!(off.finish().stuck_events.is_empty());
    }
}
