//! The closed loop in MuJoCo: read the state → sample → filter → write `ctrl` → step
//! the substeps → metrics ([`EpisodeMetrics`]) → observers. Physical collisions are MuJoCo contacts. An episode ends
//! at the goal, at timeout, at a collision, or at a non-finite state, and says why.
//!
//! Observers ([`Observer`]) see every step as plain data — the Rerun recorder is one;
//! the loop itself knows nothing of recording.

use std::time::{Duration, Instant};

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use thiserror::Error;

use drcbf_core::barrier::{Barrier, NoiseEntry};
use drcbf_core::control::QuadcopterTracker;
use drcbf_core::filter::{
    FilterConfig, FilterKind, FilterOutput, FilterStatus, Objective, SafetyFilter, SampleSource,
    Sampler, SamplerError, StepDiagnostics,
};
use drcbf_core::noise::Noise;
use drcbf_core::scenario::{QpObjective, Realize, Robot, Scenario, BUILTIN_MODELS};
use crate::{ModelLoader, 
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
    Filter(#[from] drcbf_core::filter::FilterError),
    /// The scenario and model disagree.
    #[error("{0}")]
    Mismatch(String),
}

pub use drcbf_core::outcome::Outcome;

pub use drcbf_core::metrics::{
    self, premise_ball, EpisodeEnd, EpisodeMetrics, EpisodeSummary, MetricsStep, PathMetrics,
    StuckEvent,
};
pub use drcbf_core::premise::{violation_probability, PremiseStep};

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

pub use drcbf_core::stats::quantile;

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
            let (c, r) = drcbf_core::barrier::disc(b.as_ref()).ok_or_else(|| {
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
    // `rotor_tau`: the thrust motors' first-order lag (mismatch), set on the spec.
    let load = |rotor_tau: Option<f64>| {
        let mut spec = parse_spec(&xml, &source)?;
        place_obstacles(&mut spec, &specs, &source)?;
        if let Some(tau) = rotor_tau {
            crate::mismatch::filter_rotors(&mut spec, tau, &source)?;
        }
        if scn.world.realize == Realize::Off {
            ModelLoader::spec(spec, &source).kind(kind).build()
        } else {
            ModelLoader::spec(spec, &source).kind(kind).realised(true).build()
        }
    };
    let nominal = load(None)?;
    if !scn.mismatch.changes_model() {
        return Ok(nominal);
    }
    // The simulated robot departs from the model; the controller keeps `nominal`'s
    // parameters (see `crate::mismatch`).
    let tau = scn.mismatch.rotor_time_constant_secs;
    let actual = if tau > 0.0 {
        load(Some(tau))?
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
    /// Per-step metrics ([`EpisodeMetrics::on_step`]): P_true, clearance, the premise
    /// (W1 to the samples), path and tracking errors.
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
    let x0 = plant.state();
    // Path following: the quadcopter's nominal tracks the circle by progress, not time.
    let mut follower = match (&tracker, &scn.path_following) {
        (Some(tr), Some(pf)) => Some(drcbf_core::control::CircleFollower::new(
            *tr,
            pf.max_lead_rad,
            pf.max_error_m,
            scn.control_dt_secs,
            [x0[0], x0[1]],
        )),
        _ => None,
    };
    // The diff-drive's min-norm nominal: go to the goal with its look-ahead point.
    let goto = match (scn.robot, scn.qp.objective, &scn.goal) {
        (Robot::DiffDrive, QpObjective::MinNorm, Some(goal)) => {
            Some(drcbf_core::control::LookAheadGoToGoal {
                goal: [goal.state[0], goal.state[1]],
                gain: 1.0,
                params: shared.diffdrive_params()?,
            })
        }
        _ => None,
    };
    let mut metrics = EpisodeMetrics::new(scn, kind, filter.barriers(), [x0[0], x0[1]]);

    observer.on_start(label, &plant);
    let n_steps = scn.n_steps();
    let mut out = FilterOutput::default();
    let mut ctrl = ControlReport::default();
    let mut u_nom_buf: Vec<f64> = Vec::new();
    let mut end = EpisodeEnd {
        outcome: Outcome::Timeout,
        reason: format!("ran the full {} s", scn.duration_secs),
        steps: 0,
        sim_time_secs: 0.0,
        time_to_goal_secs: None,
        relaxed_steps: 0,
        fallback_steps: 0,
    };
    let n_obs = filter.barriers().len();
    let mut sources = SampleFeed::new(scn, &filter, seed);
    let realize = scn.world.realize;
    if realize != Realize::Off {
        plant.enable_realised_obstacles()?;
    }
    // Per obstacle: MuJoCo's signed distance from the robot to the realised
    // obstacle this step (`None` where the noise has no fixed shape to realise).
    let mut realised_distance: Vec<Option<f64>> = vec![None; n_obs];
    let mut x = vec![0.0; plant.kind().state_dim()];
    for step in 0..n_steps {
        let t_step = clock(timed);
        // Read the state.
        let t = plant.time_secs();
        plant.state_into(&mut x);
        if x.iter().any(|v| !v.is_finite()) {
            end.outcome = Outcome::Failed;
            end.reason = format!("non-finite state at t = {t:.3} s");
            break;
        }
        metrics.on_state(&x);
        // Goal check before acting.
        if let Some(goal) = &scn.goal {
            let d = ((x[0] - goal.state[0]).powi(2) + (x[1] - goal.state[1]).powi(2)).sqrt();
            if d < goal.tolerance_m {
                end.outcome = Outcome::Goal;
                end.reason = format!("within {} m of the goal", goal.tolerance_m);
                end.time_to_goal_secs = Some(t);
                break;
            }
        }
        let speed = {
            let v = plant.joint_velocity();
            v[0].hypot(v[1])
        };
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
            if let Err(e) = realise_and_measure(
                &mut plant,
                filter.barriers(),
                &x,
                &sources.current,
                &mut realised_distance,
            ) {
                end.outcome = Outcome::Failed;
                end.reason = format!("realised obstacles: {e}");
                break;
            }
        }
        // Filter, into the episode's output buffers: it allocates nothing per step.
        let t_filter = clock(timed);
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
        if let Err(e) = stepped {
            end.outcome = Outcome::Failed;
            end.reason = format!("filter: {e}");
            break;
        }
        let filter_time = lap(t_filter);
        // Plant step, with this step's disturbance.
        let t_physics = clock(timed);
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
        let contacts: Vec<String> = match &stepped {
            Ok(rep) => rep
                .contacts
                .iter()
                .map(|c| c.obstacle_name.clone())
                .collect(),
            Err(_) => Vec::new(),
        };
        // Metrics of the state read and the filter's decision on it (also when MuJoCo
        // then failed: the decision was made).
        let t_metrics = clock(timed);
        metrics.on_step(&MetricsStep {
            step,
            time_secs: t,
            state: &x,
            observed: x_obs,
            speed_mps: speed,
            world,
            filter: &filter,
            output: &out,
            realised_distance: &realised_distance,
            saturated: stepped.is_ok() && ctrl.saturated,
            in_contact: !contacts.is_empty(),
        });
        let metrics_time = lap(t_metrics);
        let rep = match stepped {
            Ok(v) => v,
            Err(e) => {
                end.outcome = Outcome::Failed;
                end.reason = format!("simulation: {e}");
                end.steps = step + 1;
                break;
            }
        };
        end.steps = step + 1;
        end.sim_time_secs = rep.time_secs;
        // Observers.
        let t_observers = clock(timed);
        observer.on_step(&StepView {
            controller: label,
            step,
            time_secs: t,
            state: &x,
            diag: &out.diagnostics,
            p_true: metrics.p_true(),
            clearance: metrics.clearance(),
            premise: metrics.premise(),
            saturated: ctrl.saturated,
            contacts: &contacts,
            plant: &plant,
            stuck_since: metrics.stuck_since(),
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
            end.outcome = Outcome::Collision;
            end.reason = format!(
                "contact with {} at t = {:.3} s",
                contacts.join(", "),
                rep.time_secs
            );
            break;
        }
    }
    (end.relaxed_steps, end.fallback_steps) = filter.counts();
    let summary = metrics.finish(scn, label, end);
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

