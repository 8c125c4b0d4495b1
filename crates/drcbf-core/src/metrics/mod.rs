//! What an episode measures, step by step: the true violation probability, the
//! clearance, the premise of the guarantee, path and tracking errors, effort. The
//! loop hands each control step to [`EpisodeMetrics`] after MuJoCo has stepped,
//! before the observers, and [`EpisodeMetrics::finish`] turns the totals into the
//! [`EpisodeSummary`].

mod adversary;
pub use adversary::play_adversary;
pub mod baselines;
mod path;
mod summary;
use path::PathMeter;
pub use summary::{EpisodeSummary, PathMetrics, RowCounts, StuckEvent};

use crate::barrier::{Barrier, NoiseEntry};
use crate::control::CircularReference;
use crate::filter::{FilterKind, FilterOutput, SafetyFilter};
use crate::noise::{DiscreteLaw, Noise};
use crate::outcome::Outcome;
use crate::premise::{ObstacleStep, ObstacleVerdict, PremiseJudge, PremiseSet, PremiseStep};
use crate::scenario::{Robot, Scenario};
use crate::stats::quantile;

pub use crate::premise::{CVAR_TOLERANCE, P_TOLERANCE};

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

/// One control step as the metrics see it: the true state read at its start, the
/// world's law then, the filter's decision, and what MuJoCo did with it.
pub struct MetricsStep<'a> {
    /// Step index.
    pub step: usize,
    /// Simulation time at the start of the step \[s\].
    pub time_secs: f64,
    /// The true state at the start of the step (not the controller's estimate).
    pub state: &'a [f64],
    /// The state the controller read (equal to `state` without state noise): the
    /// theorem's `R ≤ 0` is a statement at this state, so it is checked here.
    pub observed: &'a [f64],
    /// The robot's position in the plane at the start of the step: the state's
    /// first two entries for the built-in robots, the barrier site's position for
    /// an MJCF robot (path length, tracking, the trajectory).
    pub position: [f64; 2],
    /// The robot's planar speed at the start of the step \[m/s\] (stuck detection).
    pub speed_mps: f64,
    /// The world's noise law at `time_secs`.
    pub world: &'a Noise,
    /// Per obstacle, the law the world played this step instead of `world` when an
    /// adversary answers the controller's samples (`world.adversary`): `None`
    /// otherwise.
    pub adversary: Option<&'a [DiscreteLaw]>,
    /// The filter after its step: its barriers and the samples the step used.
    pub filter: &'a SafetyFilter,
    /// The filter's input and diagnostics of the step.
    pub output: &'a FilterOutput,
    /// Per obstacle: MuJoCo's signed distance from the robot to the realised
    /// obstacle this step (`None` where nothing was realised).
    pub realised_distance: &'a [Option<f64>],
    /// Whether MuJoCo clamped the control.
    pub saturated: bool,
    /// Whether the robot touched an obstacle during the step.
    pub in_contact: bool,
}

/// How the loop ended: the facts of the run that are not accumulated per step.
#[derive(Debug, Clone)]
pub struct EpisodeEnd {
    /// Outcome.
    pub outcome: Outcome,
    /// Why, in words.
    pub reason: String,
    /// Steps run.
    pub steps: usize,
    /// Simulated time \[s\].
    pub sim_time_secs: f64,
    /// Time to goal \[s\] (go-to-goal, when reached).
    pub time_to_goal_secs: Option<f64>,
    /// Steps that needed the relaxed QP.
    pub relaxed_steps: u64,
    /// Steps that fell back to the clamped nominal.
    pub fallback_steps: u64,
}

/// Accumulates the measured fields of an [`EpisodeSummary`] over an episode: see
/// the states read with [`on_state`](Self::on_state), each control step with
/// [`on_step`](Self::on_step), and build the summary with [`finish`](Self::finish).
/// After a step, [`p_true`](Self::p_true), [`clearance`](Self::clearance),
/// [`premise`](Self::premise) and [`stuck_since`](Self::stuck_since) hold what
/// observers are shown of it. Buffers are sized up front: a step allocates nothing
/// (except when the world's law changes, once, and for the first theorem violation's
/// message).
pub struct EpisodeMetrics {
    alpha: f64,
    dt: f64,
    /// Whether the filter's risk puts a margin on the barriers (the vanilla CBF and
    /// the bare nominal use none; `risk` is reported for every filter).
    margins: bool,
    /// The quadcopter's reference, for the tracking RMSE.
    tracking: Option<CircularReference>,
    path: Option<PathMeter>,
    p_true: Vec<f64>,
    clearance: Vec<f64>,
    premises: Vec<PremiseStep>,
    /// The premise, judged obstacle-step by obstacle-step.
    judge: PremiseJudge,
    /// One realised `w` per episode (per law in force): its steps are dependent
    /// trials, so the count of physical violations gets no binomial variance.
    dependent_realisation: bool,
    /// A baseline measure's own premise and promise, checked each obstacle-step.
    baseline: Option<(baselines::BaselineSetup, baselines::BaselineCheck)>,
    /// Filter latency (risk + QP) per step \[µs\].
    latencies: Vec<f64>,
    rows: Vec<RowCounts>,
    prev_pos: Option<[f64; 2]>,
    sq_track: f64,
    t: Totals,
}

/// The running totals behind the summary's fields of the same names.
struct Totals {
    min_clearance_m: f64,
    steps_violating: usize,
    risk_positive_steps: usize,
    max_risk: f64,
    premise_held: usize,
    premise_failed: usize,
    premise_undecided: usize,
    theorem_violations: usize,
    first_theorem_violation: Option<String>,
    premise_on_support_held: usize,
    support_bound_violations: usize,
    violations_outside_premise: usize,
    cvar_checked: usize,
    cvar_violations: usize,
    cvar_slack_sum: f64,
    cvar_slack_min: f64,
    max_w1_to_samples: f64,
    max_mass_outside_support: f64,
    w1_sum: f64,
    w1_count: usize,
    /// Sums of the planar W1 bounds and their count.
    planar_sum: (f64, f64),
    planar_count: usize,
    realised_steps: usize,
    realised_violations: usize,
    realised_expected: f64,
    realised_variance: f64,
    max_p_violation: f64,
    max_p_premise_held: f64,
    /// Summed over the steps until `finish`.
    mean_p_violation: f64,
    collision_steps: usize,
    path_length_m: f64,
    control_effort: f64,
    saturated_steps: usize,
}

impl Totals {
    /// Counts one obstacle-step's verdict; `realised`: MuJoCo's signed distance to
    /// the realised obstacle, where one was realised.
    fn add_obstacle(&mut self, v: &ObstacleVerdict, realised: Option<f64>) {
        let pr = &v.premise;
        self.min_clearance_m = self.min_clearance_m.min(v.clearance);
        self.premise_on_support_held += pr.holds_on_support as usize;
        self.support_bound_violations += pr.support_bound_violated as usize;
        if let Some(slack) = v.cvar_slack {
            self.cvar_checked += 1;
            self.cvar_violations += pr.cvar_violated as usize;
            self.cvar_slack_sum += slack;
            self.cvar_slack_min = self.cvar_slack_min.min(slack);
        }
        if let Some(d) = realised {
            let p_true = v.p_true;
            self.realised_steps += 1;
            self.realised_violations += usize::from(d < 0.0);
            self.realised_expected += p_true;
            self.realised_variance += p_true * (1.0 - p_true);
        }
        if v.planar && pr.w1_lower.is_finite() && pr.w1_upper.is_finite() {
            self.planar_sum.0 += pr.w1_lower;
            self.planar_sum.1 += pr.w1_upper;
            self.planar_count += 1;
        }
        if pr.w1_to_samples.is_finite() {
            self.w1_sum += pr.w1_to_samples;
            self.w1_count += 1;
            self.max_w1_to_samples = self.max_w1_to_samples.max(pr.w1_to_samples);
        }
        self.max_mass_outside_support = self.max_mass_outside_support.max(pr.mass_outside_support);
        if pr.holds {
            self.premise_held += 1;
            self.max_p_premise_held = self.max_p_premise_held.max(v.p_seen);
        } else {
            if pr.undecided {
                self.premise_undecided += 1;
            } else {
                self.premise_failed += 1;
            }
            if v.exceeds {
                self.violations_outside_premise += 1;
            }
        }
        self.theorem_violations += pr.theorem_violated as usize;
    }
}

impl EpisodeMetrics {
    /// Metrics of a `kind` filter on `scn` with these `barriers` (the filter's), the
    /// robot starting at the planar position `p0`.
    pub fn new(
        scn: &Scenario,
        kind: FilterKind,
        barriers: &[Box<dyn Barrier>],
        p0: [f64; 2],
    ) -> Self {
        let n_obs = barriers.len();
        let (epsilon, support) = premise_ball(scn);
        Self {
            alpha: scn.filter.alpha,
            dt: scn.control_dt_secs,
            margins: !matches!(kind, FilterKind::Cbf | FilterKind::None),
            tracking: match scn.robot {
                Robot::PlanarQuadcopter => scn.reference,
                Robot::Unicycle | Robot::DiffDrive | Robot::Mjcf => None,
            },
            path: scn
                .reference
                .map(|r| PathMeter::new(r, barriers, scn.path_following.unwrap_or_default(), p0)),
            p_true: vec![0.0; n_obs],
            clearance: vec![0.0; n_obs],
            premises: vec![PremiseStep::default(); n_obs],
            judge: PremiseJudge::new(
                PremiseSet {
                    alpha: scn.filter.alpha,
                    epsilon,
                    support,
                    ball: matches!(scn.measure(), crate::risk::Measure::WassersteinBall { .. }),
                },
                scn.filter.n_samples,
            ),
            dependent_realisation: scn.world.realise == crate::scenario::Realise::PerEpisode,
            baseline: if matches!(
                kind,
                FilterKind::DrCbf | FilterKind::HoDrCbfExact | FilterKind::HoDrCbfApprox
            ) {
                baselines::BaselineSetup::new(
                    scn.measure(),
                    scn.filter.n_samples,
                    scn.filter.samples,
                    scn.filter.sampling,
                    scn.controller_noise.clone(),
                )
                .map(|b| {
                    let check = baselines::BaselineCheck::new(b.name());
                    (b, check)
                })
            } else {
                None
            },
            latencies: Vec::with_capacity(scn.n_steps()),
            rows: barriers
                .iter()
                .map(|b| RowCounts {
                    name: b.name().to_owned(),
                    active_steps: 0,
                    relaxed_steps: 0,
                    max_slack: 0.0,
                })
                .collect(),
            prev_pos: None,
            sq_track: 0.0,
            t: Totals {
                min_clearance_m: f64::INFINITY,
                steps_violating: 0,
                risk_positive_steps: 0,
                max_risk: f64::NEG_INFINITY,
                premise_held: 0,
                premise_failed: 0,
                premise_undecided: 0,
                theorem_violations: 0,
                first_theorem_violation: None,
                premise_on_support_held: 0,
                support_bound_violations: 0,
                violations_outside_premise: 0,
                cvar_checked: 0,
                cvar_violations: 0,
                cvar_slack_sum: 0.0,
                cvar_slack_min: f64::INFINITY,
                max_w1_to_samples: 0.0,
                max_mass_outside_support: 0.0,
                w1_sum: 0.0,
                w1_count: 0,
                planar_sum: (0.0, 0.0),
                planar_count: 0,
                realised_steps: 0,
                realised_violations: 0,
                realised_expected: 0.0,
                realised_variance: 0.0,
                max_p_violation: 0.0,
                max_p_premise_held: f64::NEG_INFINITY,
                mean_p_violation: 0.0,
                collision_steps: 0,
                path_length_m: 0.0,
                control_effort: 0.0,
                saturated_steps: 0,
            },
        }
    }

    /// The position of a finite true state read at the start of a step — also the
    /// one the goal check ends the episode on — adds its segment to the path length.
    pub fn on_state(&mut self, pos: [f64; 2]) {
        if let Some(p) = self.prev_pos {
            self.t.path_length_m += ((pos[0] - p[0]).powi(2) + (pos[1] - p[1]).powi(2)).sqrt();
        }
        self.prev_pos = Some(pos);
    }

    /// One control step the filter decided.
    pub fn on_step(&mut self, s: &MetricsStep<'_>) {
        let diag = &s.output.diagnostics;
        self.on_motion(s);
        let risk_max = diag
            .obstacles
            .iter()
            .map(|o| o.risk)
            .fold(f64::NEG_INFINITY, f64::max);
        self.t.max_risk = self.t.max_risk.max(risk_max);
        if let (Some(m), true) = (self.path.as_mut(), self.margins) {
            m.observe_margins(&diag.obstacles);
        }
        if risk_max > 0.0 {
            self.t.risk_positive_steps += 1;
        }
        for (row, o) in self.rows.iter_mut().zip(&diag.obstacles) {
            row.active_steps += usize::from(o.active);
            if o.slack > 0.0 {
                row.relaxed_steps += 1;
                row.max_slack = row.max_slack.max(o.slack);
            }
        }
        for (j, b) in s.filter.barriers().iter().enumerate() {
            let played = s.adversary.and_then(|a| a.get(j));
            let risk = diag.obstacles[j].risk;
            let v = self.judge.judge(&ObstacleStep {
                barrier: b.as_ref(),
                state: s.state,
                observed: s.observed,
                world: s.world,
                played,
                samples: s.filter.samples(j),
                risk,
            });
            self.p_true[j] = v.p_true;
            self.clearance[j] = v.clearance;
            self.premises[j] = v.premise;
            if let Some((setup, check)) = self.baseline.as_mut() {
                let seen = s.observed;
                let c = match b.noise_entry(seen) {
                    NoiseEntry::Additive => Some((b.value(seen, &[0.0, 0.0]), 1.0)),
                    NoiseEntry::Scaled { sigma, .. } => Some((b.value(seen, &[0.0, 0.0]), sigma)),
                    _ => None,
                };
                check.add(&match played {
                    Some(law) => setup.step_played(law, c, risk, v.p_seen, P_TOLERANCE),
                    None => setup.step(s.world, c, risk, v.p_seen, P_TOLERANCE),
                });
            }
            self.t
                .add_obstacle(&v, s.realised_distance.get(j).copied().flatten());
            if v.premise.theorem_violated && self.t.first_theorem_violation.is_none() {
                let (alpha, epsilon) = (self.alpha, self.judge.set().epsilon);
                let (step, t, p_seen) = (s.step, s.time_secs, v.p_seen);
                self.t.first_theorem_violation = Some(format!(
                    "step {step} (t = {t:.3} s), obstacle `{}`: P_true = {p_seen:.6} (at the state the controller read) > 1 − α = {:.6} with W1 = {:.6} ≤ ε = {epsilon}, R = {risk:.6} ≤ 0",
                    b.name(),
                    1.0 - alpha,
                    v.premise.w1_to_samples,
                ));
            }
        }
        let sum = &mut self.t;
        let pmax = self.p_true.iter().copied().fold(0.0, f64::max);
        sum.max_p_violation = sum.max_p_violation.max(pmax);
        sum.mean_p_violation += pmax;
        if pmax > 1.0 - self.alpha {
            sum.steps_violating += 1;
        }
        sum.control_effort += s.output.u.iter().map(|v| v * v).sum::<f64>() * self.dt;
        sum.saturated_steps += usize::from(s.saturated);
        sum.collision_steps += usize::from(s.in_contact);
    }

    /// The step's motion: path following, tracking error and the filter's latency.
    fn on_motion(&mut self, s: &MetricsStep<'_>) {
        let (t, pos) = (s.time_secs, s.position);
        if let Some(m) = self.path.as_mut() {
            m.observe(t, pos, s.speed_mps);
        }
        if let Some(reference) = &self.tracking {
            let (r, _, _) = reference.at(t);
            self.sq_track += (pos[0] - r[0]).powi(2) + (pos[1] - r[1]).powi(2);
        }
        let diag = &s.output.diagnostics;
        self.latencies
            .push((diag.risk_time + diag.qp_time).as_secs_f64() * 1e6);
    }

    /// Per-obstacle true violation probability `P_true(h(x, w) > 0)` of the last step.
    pub fn p_true(&self) -> &[f64] {
        &self.p_true
    }

    /// Per-obstacle signed clearance of the last step \[m\].
    pub fn clearance(&self) -> &[f64] {
        &self.clearance
    }

    /// Per-obstacle premise of the guarantee at the last step.
    pub fn premise(&self) -> &[PremiseStep] {
        &self.premises
    }

    /// While a stuck event is under way (path following), when it began \[s\].
    pub fn stuck_since(&self) -> Option<f64> {
        self.path.as_ref().and_then(PathMeter::stuck_since)
    }

    /// The summary of the episode of `scn` run by the controller `label`, ended as
    /// `end` says.
    pub fn finish(self, scn: &Scenario, label: &str, end: EpisodeEnd) -> EpisodeSummary {
        let t = self.t;
        let mut latencies = self.latencies;
        let n = latencies.len();
        latencies.sort_by(f64::total_cmp);
        let finite_or_nan = |v: f64| if v.is_finite() { v } else { f64::NAN };
        EpisodeSummary {
            scenario: scn.name.clone(),
            controller: label.to_owned(),
            seed: scn.seed,
            outcome: end.outcome,
            reason: end.reason,
            steps: end.steps,
            sim_time_secs: end.sim_time_secs,
            min_clearance_m: finite_or_nan(t.min_clearance_m),
            steps_violating: t.steps_violating,
            risk_positive_steps: t.risk_positive_steps,
            max_risk: finite_or_nan(t.max_risk),
            samples: scn.filter.samples,
            premise_held: t.premise_held,
            premise_failed: t.premise_failed,
            premise_undecided: t.premise_undecided,
            theorem_violations: t.theorem_violations,
            first_theorem_violation: t.first_theorem_violation,
            premise_on_support_held: t.premise_on_support_held,
            support_bound_violations: t.support_bound_violations,
            violations_outside_premise: t.violations_outside_premise,
            cvar_checked_steps: t.cvar_checked,
            baseline: self.baseline.map(|(_, c)| c),
            cvar_check_violations: t.cvar_violations,
            mean_cvar_slack: if t.cvar_checked > 0 {
                t.cvar_slack_sum / t.cvar_checked as f64
            } else {
                f64::NAN
            },
            min_cvar_slack: finite_or_nan(t.cvar_slack_min),
            mean_w1_bounds: (t.planar_count > 0).then(|| {
                let n = t.planar_count as f64;
                [t.planar_sum.0 / n, t.planar_sum.1 / n]
            }),
            mean_w1_to_samples: if t.w1_count > 0 {
                t.w1_sum / t.w1_count as f64
            } else {
                f64::NAN
            },
            max_w1_to_samples: t.max_w1_to_samples,
            max_mass_outside_support: t.max_mass_outside_support,
            realised_steps: t.realised_steps,
            realised_violations: t.realised_violations,
            realised_expected: t.realised_expected,
            // Steps sharing one realised w are not independent trials.
            realised_variance: if self.dependent_realisation {
                f64::NAN
            } else {
                t.realised_variance
            },
            max_p_violation: t.max_p_violation,
            max_p_premise_held: (t.premise_held > 0).then_some(t.max_p_premise_held),
            mean_p_violation: if n > 0 {
                t.mean_p_violation / n as f64
            } else {
                t.mean_p_violation
            },
            collision_steps: t.collision_steps,
            collisions_by_distance: None,
            time_to_goal_secs: end.time_to_goal_secs,
            tracking_rmse_m: (self.tracking.is_some() && n > 0)
                .then(|| (self.sq_track / n as f64).sqrt()),
            path: self.path.map(PathMeter::finish),
            path_length_m: t.path_length_m,
            control_effort: t.control_effort,
            relaxed_steps: end.relaxed_steps,
            fallback_steps: end.fallback_steps,
            rows: self.rows,
            saturated_steps: t.saturated_steps,
            latency_p50_us: quantile(&latencies, 0.5),
            latency_p99_us: quantile(&latencies, 0.99),
            shift_w1: scn.shift_w1(),
            alpha: self.alpha,
        }
    }
}
