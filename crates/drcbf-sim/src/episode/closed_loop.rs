//! One episode's closed loop, step by step: read the state → nominal input →
//! the world's noise → filter → MuJoCo → metrics → observers, and why it ended.

use std::ops::ControlFlow;
use std::time::Duration;

use drcbf_core::filter::{FilterKind, FilterOutput, SafetyFilter, SampleSource};
use drcbf_core::metrics::{EpisodeEnd, EpisodeMetrics, EpisodeSummary, MetricsStep};
use drcbf_core::noise::{Noise, SampleAdversary};
use drcbf_core::outcome::Outcome;
use drcbf_core::scenario::{Realise, Robot, Scenario};

use super::budget::{clock, lap, StepBudget};
use super::build::build_filter;
use super::error::EpisodeError;
use super::estimate::StateEstimate;
use super::nominal::Nominal;
use super::observer::{Observer, StepView};
use super::samples::SetSampler;
use super::world::World;
use crate::{ControlReport, Plant, SharedModel, SimError, StepReport};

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
    let mut summary = ep.metrics.finish(scn, label, end);
    summary.collisions_by_distance = shared.contact_blind().map(str::to_string);
    observer.on_end(label, &summary);
    Ok(summary)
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
    /// The world's noise, its realised obstacles and an adversary's laws.
    world: World,
    /// The state read this step.
    x: Vec<f64>,
}

impl Episode {
    /// The filter and a fresh plant at the scenario's start, and the loop's buffers.
    fn new(scn: &Scenario, kind: FilterKind, shared: &SharedModel) -> Result<Self, EpisodeError> {
        let seed = scn.seed;
        if scn.robot == drcbf_core::dynamics::Robot::Unicycle
            && scn.qp.objective == drcbf_core::scenario::QpObjective::MinNorm
        {
            // The unicycle's episodes have no nominal input; a filter stepped with
            // the caller's own `u_nom` (Python, the library) may use min-norm.
            return Err(EpisodeError::Mismatch(
                "qp.objective = \"min-norm\" (the default when [qp] is left out): the unicycle's episodes have no nominal input to stay close to; set [qp] objective = \"clf\"".into(),
            ));
        }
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
        let world = World::new(scn, &filter, seed);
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
            world,
            x,
        })
    }

    /// The step as observers see it: read at `t` at the planar `position` (and the
    /// guarded point in the world), with the
    /// obstacles in `contacts`.
    fn view<'a>(
        &'a self,
        label: &'a str,
        step: usize,
        t: f64,
        (position, guarded_point): ([f64; 2], [f64; 3]),
        contacts: &'a [String],
    ) -> StepView<'a> {
        StepView {
            controller: label,
            step,
            time_secs: t,
            state: &self.x,
            position,
            guarded_point,
            diag: &self.out.diagnostics,
            p_true: self.metrics.p_true(),
            clearance: self.metrics.clearance(),
            premise: self.metrics.premise(),
            saturated: self.ctrl.saturated,
            contacts,
            plant: &self.plant,
            stuck_since: self.metrics.stuck_since(),
        }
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
        let (position, point) = self.nominal.locate(self.plant.kind(), x);
        self.metrics.on_state(position);
        // Goal check before acting.
        if reached_goal(scn, position, point, t, end) {
            return ControlFlow::Break(());
        }
        let velocity = self.plant.joint_velocity();
        let speed = velocity[0].hypot(velocity[1]);
        let x_obs = self.estimate.observe(x);
        let u_nom = self.nominal.input(t, x_obs);
        let input = StepInput {
            step,
            t,
            x,
            x_obs,
            u_nom,
            law: scn.world_noise_at(t),
            // An adversary answers the samples of this step: it plays after the filter.
            adversary: scn.adversary_at(t),
            timed,
        };
        let decided = decide(
            &mut self.filter,
            &mut self.world,
            &mut self.plant,
            &mut self.out,
            scn,
            &input,
        );
        let filter_time = match decided {
            Ok(d) => d,
            Err(e) => return fail(end, e),
        };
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
            world: input.law,
            adversary: input.adversary.map(|_| &self.world.played[..]),
            filter: &self.filter,
            output: &self.out,
            realised_distance: &self.world.realised_distance,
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
        let t_observers = clock(timed);
        observer.on_step(&self.view(label, step, t, (position, point), &contacts));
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

/// What a step's decision is made on: the state read at `t` (true and observed),
/// the nominal input, the world's law then and the adversary playing, if any.
struct StepInput<'a> {
    step: usize,
    t: f64,
    x: &'a [f64],
    x_obs: &'a [f64],
    u_nom: Option<&'a [f64]>,
    law: &'a Noise,
    adversary: Option<SampleAdversary>,
    /// Whether the step is timed.
    timed: bool,
}

/// The world's noise and the filter's decision, into `out`: without an adversary
/// the world draws its noise first; with one it answers the filter's samples after.
/// The time from the filter's start to the end of the world's answer (zero when
/// untimed), or why the episode fails.
fn decide(
    filter: &mut SafetyFilter,
    world: &mut World,
    plant: &mut Plant,
    out: &mut FilterOutput,
    scn: &Scenario,
    s: &StepInput<'_>,
) -> Result<Duration, String> {
    let (t, x, x_obs, u_nom, law) = (s.t, s.x, s.x_obs, s.u_nom, s.law);
    if s.adversary.is_none() {
        world.realise(scn, s.step, law, plant, filter.barriers(), x)?;
    }
    // Filter, into the episode's output buffers: it allocates nothing per step.
    let t_filter = clock(s.timed);
    let stepped = match scn.filter.samples {
        SampleSource::Nominal => filter.step_into(t, x_obs, u_nom, out),
        source => {
            let mut given = SetSampler(world.sources.samples(source, law));
            filter.step_with_sampler_into(t, x_obs, u_nom, &mut given, out)
        }
    };
    if let Err(e) = stepped {
        return Err(format!("filter: {e}"));
    }
    if let Some(adv) = s.adversary {
        world.answer(adv, scn, filter, plant, x, x_obs)?;
    }
    if scn.filter.samples == SampleSource::Window {
        world.sources.observe();
    }
    Ok(lap(t_filter))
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

/// Whether the planar position `p` read at `t` is within the goal's tolerance (for an
/// MJCF robot's 3-D goal, the guarded point `point` in x, y and z); then `end` says so.
fn reached_goal(
    scn: &Scenario,
    p: [f64; 2],
    point: [f64; 3],
    t: f64,
    end: &mut EpisodeEnd,
) -> bool {
    if let Some(goal) = &scn.goal {
        let d2 = if scn.robot == Robot::Mjcf && goal.state.len() == 3 {
            (0..3)
                .map(|k| (point[k] - goal.state[k]).powi(2))
                .sum::<f64>()
        } else {
            (p[0] - goal.state[0]).powi(2) + (p[1] - goal.state[1]).powi(2)
        };
        let d = d2.sqrt();
        if d < goal.tolerance_m {
            end.outcome = Outcome::Goal;
            end.reason = format!("within {} m of the goal", goal.tolerance_m);
            end.time_to_goal_secs = Some(t);
            return true;
        }
    }
    false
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
