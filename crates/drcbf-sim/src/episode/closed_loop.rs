//! One episode's closed loop, step by step: read the state → nominal input →
//! the world's noise → filter → MuJoCo → metrics → observers, and why it ended.

use std::ops::ControlFlow;
use std::time::{Duration, Instant};

use drcbf_core::control::{CircleFollower, LookAheadGoToGoal, QuadcopterTracker};
use drcbf_core::filter::{FilterKind, FilterOutput, SafetyFilter, SampleSource, StepDiagnostics};
use drcbf_core::metrics::play_adversary;
use drcbf_core::noise::{DiscreteLaw, Noise};
use drcbf_core::scenario::{QpObjective, Realise, Robot, Scenario};

use super::mjcf::MjcfNominalController;
use super::{
    build_filter, copy_into, realise_and_measure, EpisodeEnd, EpisodeError, EpisodeMetrics,
    EpisodeSamples, EpisodeSummary, MetricsStep, Observer, Outcome, SetSampler, StateEstimate,
    StepBudget, StepView,
};
use crate::{ControlReport, Plant, SharedModel, SimError, StepReport};

/// A clock read when timing is on.
fn clock(on: bool) -> Option<Instant> {
    on.then(Instant::now)
}

/// The time since `from` (zero when timing is off).
fn lap(from: Option<Instant>) -> Duration {
    from.map_or(Duration::ZERO, |t| t.elapsed())
}

/// Runs one episode of `kind` on a fresh plant; with `budget`, adds each control
/// step's phase times to it.
pub(super) fn run_episode_inner(
    scn: &Scenario,
    kind: FilterKind,
    label: &str,
    shared: &SharedModel,
    observer: &mut dyn Observer,
    mut budget: Option<&mut StepBudget>,
) -> Result<EpisodeSummary, EpisodeError> {
    let mut ep = Episode::new(scn, kind, shared)?;
    observer.on_start(label, &ep.plant);
    let n_steps = scn.n_steps();
    let mut end = EpisodeEnd {
        outcome: Outcome::Timeout,
        reason: format!("ran the full {} s", scn.duration_secs),
        steps: 0,
        sim_time_secs: 0.0,
        time_to_goal_secs: None,
        relaxed_steps: 0,
        fallback_steps: 0,
    };
    if scn.world.realise != Realise::Off {
        ep.plant.enable_realised_obstacles()?;
    }
    for step in 0..n_steps {
        let flow = ep.step(scn, label, step, &mut end, observer, budget.as_deref_mut());
        if flow.is_break() {
            break;
        }
        if observer.interrupted() {
            return Err(EpisodeError::Interrupted);
        }
    }
    (end.relaxed_steps, end.fallback_steps) = ep.filter.counts();
    let summary = ep.metrics.finish(scn, label, end);
    observer.on_end(label, &summary);
    Ok(summary)
}

/// The nominal controller of the scenario, if any, and its input buffer.
struct Nominal {
    tracker: Option<QuadcopterTracker>,
    /// Path following: the quadcopter's nominal tracks the circle by progress, not time.
    follower: Option<CircleFollower>,
    /// The diff-drive's min-norm nominal: go to the goal with its look-ahead point.
    goto: Option<LookAheadGoToGoal>,
    /// An MJCF robot's nominal (site or joint PD through its derived model).
    mjcf: Option<MjcfNominalController>,
    /// The nominal input, kept across steps (no per-step allocation).
    buf: Vec<f64>,
}

impl Nominal {
    /// The quadcopter's tracker of the scenario's reference (`None` for the others).
    fn tracker(
        scn: &Scenario,
        shared: &SharedModel,
    ) -> Result<Option<QuadcopterTracker>, EpisodeError> {
        Ok(match scn.robot {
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
            Robot::Unicycle | Robot::DiffDrive | Robot::Mjcf => None,
        })
    }

    /// The nominal of the scenario, given its `tracker`, from the start `x0`.
    fn new(
        scn: &Scenario,
        shared: &SharedModel,
        tracker: Option<QuadcopterTracker>,
        x0: [f64; 2],
    ) -> Result<Self, EpisodeError> {
        let follower = match (&tracker, &scn.path_following) {
            (Some(tr), Some(pf)) => Some(CircleFollower::new(
                *tr,
                pf.max_lead_rad,
                pf.max_error_m,
                scn.control_dt_secs,
                x0,
            )),
            _ => None,
        };
        let goto = match (scn.robot, scn.qp.objective, &scn.goal) {
            (Robot::DiffDrive, QpObjective::MinNorm, Some(goal)) => Some(LookAheadGoToGoal {
                goal: [goal.state[0], goal.state[1]],
                gain: 1.0,
                params: shared.diffdrive_params()?,
            }),
            _ => None,
        };
        let mjcf = match scn.robot {
            Robot::Mjcf => {
                let model = super::mjcf::controller_model(scn, shared)?;
                Some(MjcfNominalController::new(scn, &model)?)
            }
            _ => None,
        };
        Ok(Self {
            tracker,
            follower,
            goto,
            mjcf,
            buf: Vec::new(),
        })
    }

    /// The robot's planar position at the state `x`.
    fn position(&self, x: &[f64]) -> [f64; 2] {
        match &self.mjcf {
            Some(m) => m.position(x),
            None => [x[0], x[1]],
        }
    }

    /// The nominal input at time `t` for the observed state `x_obs`, if any.
    fn input(&mut self, t: f64, x_obs: &[f64]) -> Option<&[f64]> {
        if let Some(m) = &self.mjcf {
            m.control(x_obs, &mut self.buf);
            return Some(&self.buf[..]);
        }
        let has_nom = match self.follower.as_mut() {
            Some(f) => copy_into(&mut self.buf, &f.control(x_obs)),
            None => match (&self.tracker, &self.goto) {
                (Some(tr), _) => copy_into(&mut self.buf, &tr.control(t, x_obs)),
                (None, Some(g)) => copy_into(&mut self.buf, &g.control(x_obs)),
                (None, None) => false,
            },
        };
        has_nom.then_some(&self.buf[..])
    }
}

/// What the control steps of an episode carry from one to the next.
struct Episode {
    filter: SafetyFilter,
    plant: Plant,
    /// State-estimate noise (mismatch): what the controller reads; metrics use the truth.
    estimate: StateEstimate,
    substeps: usize,
    nominal: Nominal,
    metrics: EpisodeMetrics,
    out: FilterOutput,
    ctrl: ControlReport,
    sources: EpisodeSamples,
    /// Per obstacle: MuJoCo's signed distance from the robot to the realised
    /// obstacle this step (`None` where the noise has no fixed shape to realise).
    realised_distance: Vec<Option<f64>>,
    /// The state read this step.
    x: Vec<f64>,
    /// The law the realised noise was last drawn from (per-episode realisation
    /// draws again when a shift changes the law, so `w` follows the law in force).
    realised_under: Option<Noise>,
    /// Per obstacle, the law a `world.adversary` played this step, and scratch.
    played: Vec<DiscreteLaw>,
    scratch: Vec<f64>,
}

impl Episode {
    /// The filter and a fresh plant at the scenario's start, and the loop's buffers.
    fn new(scn: &Scenario, kind: FilterKind, shared: &SharedModel) -> Result<Self, EpisodeError> {
        let seed = scn.seed;
        let filter = build_filter(scn, kind, shared, seed)?;
        let mut plant = shared.spawn()?;
        plant.set_control_delay(scn.mismatch.control_delay_steps as usize);
        plant.reset(&scn.start_state())?;
        let estimate = StateEstimate::new(scn.mismatch.state_noise_std.clone(), seed);
        let substeps = shared.substeps_for(scn.control_dt_secs)?;
        let tracker = Nominal::tracker(scn, shared)?;
        let x0 = plant.state();
        let nominal = Nominal::new(scn, shared, tracker, [x0[0], x0[1]])?;
        let p0 = nominal.position(x0.as_slice());
        let metrics = EpisodeMetrics::new(scn, kind, filter.barriers(), p0);
        let n_obs = filter.barriers().len();
        let sources = EpisodeSamples::new(scn, &filter, seed);
        let x = vec![0.0; shared.state_dim()];
        Ok(Self {
            filter,
            plant,
            estimate,
            substeps,
            nominal,
            metrics,
            out: FilterOutput::default(),
            ctrl: ControlReport::default(),
            sources,
            realised_distance: vec![None; n_obs],
            x,
            realised_under: None,
            played: (0..n_obs)
                .map(|_| DiscreteLaw::with_capacity(scn.filter.n_samples))
                .collect(),
            scratch: Vec::with_capacity(scn.filter.n_samples),
        })
    }

    /// One control step; `Break` when the episode ends, with `end` saying why.
    fn step(
        &mut self,
        scn: &Scenario,
        label: &str,
        step: usize,
        end: &mut EpisodeEnd,
        observer: &mut dyn Observer,
        budget: Option<&mut StepBudget>,
    ) -> ControlFlow<()> {
        let timed = budget.is_some();
        let t_step = clock(timed);
        // Read the state.
        let t = self.plant.time_secs();
        self.plant.state_into(&mut self.x);
        let x: &[f64] = &self.x;
        if x.iter().any(|v| !v.is_finite()) {
            return fail(end, format!("non-finite state at t = {t:.3} s"));
        }
        let position = self.nominal.position(x);
        self.metrics.on_state(position);
        // Goal check before acting.
        if reached_goal(scn, position, t, end) {
            return ControlFlow::Break(());
        }
        let velocity = self.plant.joint_velocity();
        let speed = velocity[0].hypot(velocity[1]);
        let x_obs = self.estimate.observe(x);
        let u_nom = self.nominal.input(t, x_obs);
        let world = scn.world_noise_at(t);
        // An adversary answers the samples of this step: it plays after the filter.
        let adversary = scn.adversary_at(t);
        if adversary.is_none() {
            if fresh_noise(scn, step, world, self.realised_under.as_ref()) {
                self.sources.realise(world);
                if self.realised_under.as_ref() != Some(world) {
                    self.realised_under = Some(world.clone());
                }
            }
            if let Err(e) = realise_obstacles(
                scn,
                &mut self.plant,
                self.filter.barriers(),
                x,
                &self.sources.current,
                &mut self.realised_distance,
            ) {
                return fail(end, e);
            }
        }
        // Filter, into the episode's output buffers: it allocates nothing per step.
        let t_filter = clock(timed);
        let stepped = match scn.filter.samples {
            SampleSource::Nominal => self.filter.step_into(t, x_obs, u_nom, &mut self.out),
            source => {
                let mut given = SetSampler(self.sources.samples(source, world));
                self.filter
                    .step_with_sampler_into(t, x_obs, u_nom, &mut given, &mut self.out)
            }
        };
        if let Err(e) = stepped {
            return fail(end, format!("filter: {e}"));
        }
        if let Some(adv) = adversary {
            let hi = scn.filter.support.map(|s| s[1]);
            let level = (scn.filter.alpha, hi);
            play_adversary(
                adv,
                &self.filter,
                x_obs,
                level,
                &mut self.played,
                &mut self.scratch,
            );
            if scn.world.realise != Realise::Off || scn.filter.samples == SampleSource::Window {
                self.sources.realise_from(&self.played);
            }
            if let Err(e) = realise_obstacles(
                scn,
                &mut self.plant,
                self.filter.barriers(),
                x,
                &self.sources.current,
                &mut self.realised_distance,
            ) {
                return fail(end, e);
            }
        }
        if scn.filter.samples == SampleSource::Window {
            self.sources.observe();
        }
        let filter_time = lap(t_filter);
        let t_physics = clock(timed);
        let stepped = advance_plant(
            &mut self.plant,
            scn,
            t,
            &self.out.u,
            self.substeps,
            &mut self.ctrl,
        );
        let physics_time = lap(t_physics);
        let contacts = contact_names(&stepped);
        // Metrics of the state read and the filter's decision on it (also when MuJoCo
        // then failed: the decision was made).
        let t_metrics = clock(timed);
        self.metrics.on_step(&MetricsStep {
            step,
            time_secs: t,
            state: x,
            observed: x_obs,
            position,
            speed_mps: speed,
            world,
            adversary: adversary.map(|_| &self.played[..]),
            filter: &self.filter,
            output: &self.out,
            realised_distance: &self.realised_distance,
            saturated: stepped.is_ok() && self.ctrl.saturated,
            in_contact: !contacts.is_empty(),
        });
        let metrics_time = lap(t_metrics);
        end.steps = step + 1;
        let rep = match stepped {
            Ok(v) => v,
            Err(e) => return fail(end, format!("simulation: {e}")),
        };
        end.sim_time_secs = rep.time_secs;
        // Observers.
        let t_observers = clock(timed);
        observer.on_step(&StepView {
            controller: label,
            step,
            time_secs: t,
            state: x,
            position,
            diag: &self.out.diagnostics,
            p_true: self.metrics.p_true(),
            clearance: self.metrics.clearance(),
            premise: self.metrics.premise(),
            saturated: self.ctrl.saturated,
            contacts: &contacts,
            plant: &self.plant,
            stuck_since: self.metrics.stuck_since(),
        });
        if let Some(b) = budget {
            let observers = lap(t_observers);
            let times = [filter_time, physics_time, metrics_time, observers];
            b.add_step(&self.out.diagnostics, times, t_step);
        }
        if !contacts.is_empty() {
            return collision(end, &contacts, rep.time_secs);
        }
        ControlFlow::Continue(())
    }
}

/// Sets the realised twins from this step's noise `current` and measures the
/// robot's distance to them, when the world is realised.
fn realise_obstacles(
    scn: &Scenario,
    plant: &mut Plant,
    barriers: &[Box<dyn drcbf_core::barrier::Barrier>],
    x: &[f64],
    current: &[Vec<f64>],
    out: &mut Vec<Option<f64>>,
) -> Result<(), String> {
    if scn.world.realise == Realise::Off {
        return Ok(());
    }
    realise_and_measure(plant, barriers, x, current, out)
        .map_err(|e| format!("realised obstacles: {e}"))
}

/// Ends the episode at a contact with the obstacles `contacts`.
fn collision(end: &mut EpisodeEnd, contacts: &[String], time_secs: f64) -> ControlFlow<()> {
    end.outcome = Outcome::Collision;
    end.reason = format!(
        "contact with {} at t = {:.3} s",
        contacts.join(", "),
        time_secs
    );
    ControlFlow::Break(())
}

/// Ends the episode as `failed`, for `reason`.
fn fail(end: &mut EpisodeEnd, reason: String) -> ControlFlow<()> {
    end.outcome = Outcome::Failed;
    end.reason = reason;
    ControlFlow::Break(())
}

/// Whether the position `p` read at `t` is within the goal's tolerance; then `end`
/// says so.
fn reached_goal(scn: &Scenario, p: [f64; 2], t: f64, end: &mut EpisodeEnd) -> bool {
    if let Some(goal) = &scn.goal {
        let d = ((p[0] - goal.state[0]).powi(2) + (p[1] - goal.state[1]).powi(2)).sqrt();
        if d < goal.tolerance_m {
            end.outcome = Outcome::Goal;
            end.reason = format!("within {} m of the goal", goal.tolerance_m);
            end.time_to_goal_secs = Some(t);
            return true;
        }
    }
    false
}

/// Whether the world draws its noise this step: per step, or once per episode —
/// once per law in force, so a shift mid-episode draws `w` from the new law.
fn fresh_noise(scn: &Scenario, step: usize, world: &Noise, drawn_under: Option<&Noise>) -> bool {
    match scn.world.realise {
        Realise::PerStep => true,
        Realise::PerEpisode => step == 0 || drawn_under != Some(world),
        Realise::Off => scn.filter.samples == SampleSource::Window,
    }
}

/// Plant step, with this step's disturbance (a gust under way at `t`, else none).
fn advance_plant(
    plant: &mut Plant,
    scn: &Scenario,
    t: f64,
    u: &[f64],
    substeps: usize,
    ctrl: &mut ControlReport,
) -> Result<StepReport, SimError> {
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
    gust_result.and_then(|_| plant.advance_into(u, substeps, ctrl))
}

/// The obstacles in contact during the step (none when it failed).
fn contact_names(stepped: &Result<StepReport, SimError>) -> Vec<String> {
    match stepped {
        Ok(rep) => rep
            .contacts
            .iter()
            .map(|c| c.obstacle_name.clone())
            .collect(),
        Err(_) => Vec::new(),
    }
}

impl StepBudget {
    /// Adds one control step: the filter's phases from its diagnostics `d`, and
    /// `[filter, physics, metrics, observers]` times; the rest of the time since
    /// `t_step` is `other`.
    fn add_step(&mut self, d: &StepDiagnostics, times: [Duration; 4], t_step: Option<Instant>) {
        let [filter_time, physics_time, metrics_time, observers] = times;
        let grad = d.gradient_time.min(d.risk_time);
        let inner = d.sample_time + d.risk_time + d.qp_time;
        self.steps += 1;
        self.physics += physics_time;
        self.sampling += d.sample_time;
        self.risk += d.risk_time - grad;
        self.gradient += grad;
        self.qp += d.qp_time;
        self.filter_other += filter_time.saturating_sub(inner);
        self.metrics += metrics_time;
        self.observers += observers;
        self.other +=
            lap(t_step).saturating_sub(filter_time + metrics_time + physics_time + observers);
    }
}
