//! The closed loop in MuJoCo: read the state → sample → filter → write `ctrl` → step
//! the substeps → metrics ([`EpisodeMetrics`]) → observers. Physical collisions are MuJoCo contacts. An episode ends
//! at the goal, at timeout, at a collision, or at a non-finite state, and says why.
//!
//! Observers ([`Observer`]) see every step as plain data — the Rerun recorder is one;
//! the loop itself knows nothing of recording.

use std::time::Duration;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use thiserror::Error;

use crate::{parse_spec, place_obstacles, ModelLoader, ObstacleSpec, Plant, SharedModel, SimError};
use drcbf_core::barrier::{Barrier, NoiseEntry};
use drcbf_core::dynamics::{ControlAffine, Robot};
use drcbf_core::filter::{
    FilterKind, FilterStatus, SafetyFilter, SampleSource, Sampler, SamplerError, StepDiagnostics,
};
use drcbf_core::noise::{DiscreteLaw, Noise};
use drcbf_core::scenario::{Realise, Scenario, BUILTIN_MODELS};

mod closed_loop;
pub(crate) mod mjcf;

use self::closed_loop::run_episode_inner;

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
    /// The observer asked the loop to stop (Ctrl-C in the Python package); the
    /// episode has no summary.
    #[error("interrupted")]
    Interrupted,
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
    /// The robot's position in the plane: `state[0..2]` for the built-in robots, the
    /// barrier site's position for an MJCF robot.
    pub position: [f64; 2],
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
    /// [`EpisodeError::Interrupted`].
    fn interrupted(&self) -> bool {
        false
    }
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
        if scn.world.realise == Realise::Off {
            ModelLoader::spec(spec, &source).kind(kind).build()
        } else {
            ModelLoader::spec(spec, &source)
                .kind(kind)
                .realised(true)
                .build()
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
    if scn.robot == Robot::Mjcf {
        let model = mjcf::controller_model(scn, shared)?;
        return mjcf::barriers(scn, &model, shared);
    }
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
    let (model, barriers): (Box<dyn ControlAffine + Send + Sync>, _) = if scn.robot == Robot::Mjcf {
        // The controller's model derived from its MJCF, the barriers on its site.
        let model = mjcf::controller_model(scn, shared)?;
        let barriers = mjcf::barriers(scn, &model, shared)?;
        (Box::new(model), barriers)
    } else {
        (
            Box::new(shared.analytic_model()?),
            build_barriers(scn, shared)?,
        )
    };
    let cfg = scn
        .filter_config(kind, seed)
        .map_err(|e| EpisodeError::Mismatch(e.to_string()))?;
    Ok(SafetyFilter::new(cfg, model, barriers)?)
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
struct EpisodeSamples {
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

impl EpisodeSamples {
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
                SampleSource::World => world.fill(&mut self.data_rng, set),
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

    /// The world realises this step's noise from the laws an adversary played, one
    /// per obstacle (scalar noise).
    fn realise_from(&mut self, laws: &[DiscreteLaw]) {
        for (cur, law) in self.current.iter_mut().zip(laws) {
            cur.clear();
            cur.push(law.sample(&mut self.world_rng));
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
struct SetSampler<'a>(&'a [Vec<f64>]);

impl Sampler for SetSampler<'_> {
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

/// Whether a filter status is the hard QP's optimum.
pub fn is_optimal(s: &Option<FilterStatus>) -> bool {
    matches!(s, Some(FilterStatus::Optimal))
}

/// Filter latency of a step (risk + QP).
pub fn latency(d: &StepDiagnostics) -> Duration {
    d.risk_time + d.qp_time
}
