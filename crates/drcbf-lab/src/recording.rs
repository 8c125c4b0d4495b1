//! The closed loop's Rerun observer: copies each step, and the MuJoCo scene it
//! runs in, into the recorder's own plain data types (`drcbf-record` knows nothing
//! of the simulator; this is where the two meet). The first error is kept and returned by [`RunRecorder::finish`].
//!
//! Every recording carries a blueprint: the default [`ViewLayout`] of the compared
//! controllers (or a user's file), sent by [`RunRecorder::start`], or at the
//! latest by [`RunRecorder::finish`]; and a legend naming each controller's
//! colour, updated with its outcome when its episode ends.

use std::collections::HashMap;
use std::path::PathBuf;

use drcbf_core::barrier::BarrierSpec;
use drcbf_core::filter::FilterStatus;
use drcbf_core::scenario::Scenario;
use drcbf_record::{
    paths, BlueprintMessages, Camera, EventLevel, GeomShape, GeomVisual, Goal, NoiseBand,
    ObstacleStep, PlacedGeom, Pose, RecordConfig, RecordError, RecordSink, Recorder, Scene,
    StepRecord, ViewLayout,
};
use drcbf_sim::episode::{premise_ball, EpisodeSummary, Observer, StepView};
use drcbf_sim::{GeomView, Plant, Robot, SharedModel};

/// Records every controller of a run into one recording.
pub struct RunRecorder {
    rec: Recorder,
    scene: Scene,
    scene_logged: bool,
    error: Option<RecordError>,
    saturated: HashMap<String, bool>,
    /// Controllers whose robot is stuck now (an event was logged at its start).
    stuck: std::collections::HashSet<String>,
    last_status: HashMap<String, i32>,
    /// The default blueprint's layout; its controllers fill in as they start.
    layout: ViewLayout,
    blueprint_sent: bool,
    /// Head of the legend: scenario and filter parameters.
    legend_head: String,
    /// Legend rows: (controller, outcome so far), in colour order.
    legend_rows: Vec<(String, String)>,
    /// The premise's W1 radius, drawn as the ε line (`None`: the measure has no
    /// ball, no line).
    premise_epsilon: Option<f64>,
}

/// Opens a recording of `scn`'s run into `sink`, with the model's scene, the
/// inputs' names and the legend's head.
pub fn open(
    scn: &Scenario,
    shared: &SharedModel,
    sink: RecordSink,
) -> Result<RunRecorder, RecordError> {
    let rec = Recorder::from_config(
        &RecordConfig::from_sink(sink).with_application_id(format!("drcbf-{}", scn.name)),
    )?;
    let kind = shared.kind();
    let inputs: Vec<String> = shared.actuator_names();
    rec.set_input_names(&inputs);
    let scene = scene_of(scn, shared);
    // Seen straight at the plane of motion, whose second axis points up (y for
    // the unicycle seen from above, z for the quadcopter seen from the side).
    let camera = camera_bounds(&scene, kind, start_of(scn, kind, shared))
        .map(|(lo, hi)| Camera::fitted(lo, hi, view_normal(kind), kind.plane_to_world([0.0, 1.0])));
    let layout = ViewLayout {
        controllers: Vec::new(),
        // One view per barrier row, in the scenario's order (the model's obstacle geoms
        // missed state bounds and joint limits, and listed walls in geom order).
        obstacles: scn.obstacles.iter().map(|o| o.name().to_owned()).collect(),
        inputs,
        premise: true,
        camera,
    };
    let f = &scn.filter;
    let (premise_epsilon, _) = premise_ball(scn);
    // Only the ball reads ε: for the other measures the legend says so and no ε
    // line is drawn (the legend used to say "ε = 0.01" over an ε = 0 line).
    let has_ball = f.measure == drcbf_core::scenario::MeasureName::WassersteinBall;
    let eps = if has_ball {
        format!("ε = {}", f.epsilon_value())
    } else {
        format!("ε unused by `{}`", f.measure.as_str())
    };
    let legend_head = format!(
        "**{}** · {} · seed {}\n\nα = {} · {eps} · N = {} samples ({}) · measure `{}` · world noise {} (W1 = {:.4} from the nominal)",
        scn.name,
        kind.label(),
        scn.seed,
        f.alpha,
        f.n_samples,
        f.samples.as_str(),
        f.measure.as_str(),
        scn.true_noise.label(),
        scn.shift_w1(),
    );
    Ok(RunRecorder {
        rec,
        scene,
        scene_logged: false,
        error: None,
        saturated: HashMap::new(),
        stuck: std::collections::HashSet::new(),
        last_status: HashMap::new(),
        layout,
        blueprint_sent: false,
        legend_head,
        legend_rows: Vec::new(),
        premise_epsilon: has_ball.then_some(premise_epsilon),
    })
}

/// The side of the plane of motion the camera looks from: +z above the
/// unicycle, −y in front of the quadcopter (so that x runs to the right).
fn view_normal(kind: Robot) -> [f64; 3] {
    let n = kind.plane_normal();
    if n[1] > 0.0 {
        n.map(|v| -v)
    } else {
        n
    }
}

/// `p` moved 2 cm towards the camera: lines in the plane of motion (rings,
/// trajectories) would otherwise be drawn exactly on the floor and flicker
/// in and out of it.
fn lift(kind: Robot, p: [f64; 3]) -> [f64; 3] {
    let n = view_normal(kind);
    [0, 1, 2].map(|i| p[i] + 0.02 * n[i])
}

/// The robot's start in the world.
fn start_of(scn: &Scenario, kind: Robot, shared: &SharedModel) -> [f64; 3] {
    if kind == Robot::Mjcf {
        // The barrier site's position at the initial state (its first entries are
        // joint coordinates, not a position).
        return mjcf_site_start(scn, shared).unwrap_or([0.0; 3]);
    }
    kind.plane_to_world([
        scn.initial_state.first().copied().unwrap_or(0.0),
        scn.initial_state.get(1).copied().unwrap_or(0.0),
    ])
}

/// Where an MJCF robot's guarded point (site, body or geom) is at the scenario's
/// initial state.
fn mjcf_site_start(scn: &Scenario, shared: &SharedModel) -> Option<[f64; 3]> {
    drcbf_sim::episode::guarded_point_at(scn, shared, &scn.initial_state)
}

/// What the camera must see: the scene, and the floor when it is seen from
/// above (it covers the start too). Seen from the side (the quadcopter), the
/// floor is far below the motion and left out of the fit.
fn camera_bounds(scene: &Scene, kind: Robot, start: [f64; 3]) -> Option<([f64; 3], [f64; 3])> {
    let (mut lo, mut hi) = scene.bounds()?;
    for i in 0..3 {
        lo[i] = lo[i].min(start[i]);
        hi[i] = hi[i].max(start[i]);
    }
    if let Some(floor) = scene.floor.as_ref().filter(|_| view_normal(kind)[2] > 0.5) {
        let half = match floor.visual.shape {
            GeomShape::Plane { half_extents } => [half_extents[0], half_extents[1], 0.0],
            _ => [0.0; 3],
        };
        for i in 0..3 {
            lo[i] = lo[i].min(floor.pose.pos[i] - half[i]);
            hi[i] = hi[i].max(floor.pose.pos[i] + half[i]);
        }
    }
    Some((lo, hi))
}

/// Whether the recording draws geoms of this type (everything but height
/// fields and signed distance fields).
fn drawn(shape: drcbf_sim::GeomType) -> bool {
    !matches!(
        shape,
        drcbf_sim::GeomType::HeightField | drcbf_sim::GeomType::Other
    )
}

/// The geom's shape for the recording; a mesh is drawn as its triangles, from
/// `shared`'s mesh data.
fn shape_of(v: &GeomView<'_>, shared: &SharedModel) -> Option<GeomShape> {
    let s = v.info.size;
    Some(match v.info.shape {
        drcbf_sim::GeomType::Box => GeomShape::Box { half_extents: s },
        drcbf_sim::GeomType::Mesh => {
            let mesh = shared.geom_mesh(v.info.id)?;
            GeomShape::Mesh {
                vertices: mesh.vertices,
                triangles: mesh.triangles,
            }
        }
        drcbf_sim::GeomType::Sphere => GeomShape::Sphere { radius: s[0] },
        drcbf_sim::GeomType::Ellipsoid => GeomShape::Ellipsoid { half_extents: s },
        drcbf_sim::GeomType::Capsule => GeomShape::Capsule {
            radius: s[0],
            half_length: s[1],
        },
        drcbf_sim::GeomType::Cylinder => GeomShape::Cylinder {
            radius: s[0],
            half_length: s[1],
        },
        drcbf_sim::GeomType::Plane => GeomShape::Plane {
            half_extents: [
                if s[0] > 0.0 { s[0] } else { 10.0 },
                if s[1] > 0.0 { s[1] } else { 10.0 },
            ],
        },
        drcbf_sim::GeomType::HeightField | drcbf_sim::GeomType::Other => return None,
    })
}

/// The robot geoms the recording draws, in geom order: the ones
/// [`RunRecorder`]'s `on_start` logged and each step poses.
fn robot_geoms<'a>(geoms: &'a [GeomView<'a>]) -> impl Iterator<Item = &'a GeomView<'a>> {
    geoms
        .iter()
        .filter(|g| g.info.is_robot && drawn(g.info.shape))
}

fn geom_name(v: &GeomView<'_>) -> String {
    v.info
        .name
        .clone()
        .unwrap_or_else(|| format!("geom_{}", v.info.id))
}

fn scene_of(scn: &Scenario, shared: &SharedModel) -> Scene {
    let kind = shared.kind();
    let mut scene = Scene::default();
    // Static geoms: poses from a fresh plant at its initial state.
    if let Ok(mut plant) = shared.spawn() {
        let _ = plant.reset(&scn.initial_state);
        for g in plant.geoms() {
            let Some(shape) = shape_of(&g, shared) else {
                continue;
            };
            let placed = PlacedGeom {
                visual: GeomVisual {
                    name: geom_name(&g),
                    shape,
                    rgba: g.info.rgba,
                },
                pose: Pose {
                    pos: g.pos,
                    mat: g.mat,
                },
            };
            let wall = scn.obstacles.iter().any(|o| {
                matches!(o, BarrierSpec::HalfPlane { .. })
                    && Some(o.name()) == g.info.name.as_deref()
            });
            if g.info.is_obstacle && wall {
                scene.walls.push(placed);
            } else if g.info.is_obstacle {
                scene.obstacles.push(placed);
            } else if !g.info.is_robot
                && matches!(g.info.shape, drcbf_sim::GeomType::Plane)
                && scene.floor.is_none()
            {
                scene.floor = Some(placed);
            }
        }
    }
    let start = start_of(scn, kind, shared);
    // Noisy band of the robot's centre: where ρ² − d² + w = 0 for |w| ≤ 2σ of the
    // controller's noise, ρ the obstacle radius grown by the robot's.
    let two_sigma = 2.0 * scn.controller_noise.std_dev();
    let grow = shared.robot_radius_m();
    // Discs and balls only: a wall's or a geometry obstacle's noise is no ring.
    let ringed = |name: &str| {
        scn.obstacles.iter().any(|o| {
            o.name() == name
                && matches!(
                    o,
                    BarrierSpec::Circle { .. }
                        | BarrierSpec::NoisyRim { .. }
                        | BarrierSpec::UncertainCentre { .. }
                        | BarrierSpec::Sphere { .. }
                )
        })
    };
    for o in shared.obstacles().iter().filter(|o| ringed(&o.name)) {
        let r2 = (o.radius_m + grow).powi(2);
        scene.bands.push(NoiseBand {
            obstacle: o.name.clone(),
            center: lift(kind, kind.plane_to_world(o.centre)),
            inner_radius_m: (r2 - two_sigma).max(0.0).sqrt(),
            outer_radius_m: (r2 + two_sigma).sqrt(),
            // Light and neutral: the controllers' colours are for the robots.
            rgba: [0.95, 0.95, 0.85, 0.7],
            normal: kind.plane_normal(),
        });
    }
    if let Some(g) = &scn.goal {
        scene.goal = Some(Goal {
            // A 3-D goal (an MJCF robot's point in space) where it is.
            position: match (kind, g.state.as_slice()) {
                (Robot::Mjcf, [x, y, z]) => [*x, *y, *z],
                _ => kind.plane_to_world([g.state[0], g.state[1]]),
            },
            radius_m: g.tolerance_m,
        });
    }
    if let Some(r) = &scn.reference {
        scene.reference = r
            .polyline(180)
            .into_iter()
            .map(|p| kind.plane_to_world(p))
            .collect();
    }
    fit_floor(&mut scene, start, kind.plane_normal());
    scene
}

/// Sizes the floor to the scene and the start, with a margin, instead of the
/// model's (MuJoCo's plane is as large as its MJCF says, 20 m × 20 m in the
/// built-in models, or infinite), centres it under them, and darkens it so the
/// light bands and coloured trajectories stand out.
fn fit_floor(scene: &mut Scene, start: [f64; 3], normal: [f64; 3]) {
    let Some(bounds) = scene.bounds() else { return };
    let Some(floor) = &mut scene.floor else {
        return;
    };
    let lo = [0, 1, 2].map(|i| bounds.0[i].min(start[i]));
    let hi = [0, 1, 2].map(|i| bounds.1[i].max(start[i]));
    let extent = (0..3).map(|i| hi[i] - lo[i]).fold(0.0, f64::max);
    // The floor plane spans world x and y (MuJoCo's planes lie in their own xy
    // plane; the built-in floors are not rotated); its height stays. Along the
    // plane of motion it gets a margin; across it (the quadcopter's y, the
    // depth of a side view) only a little, so it is seen as a ground strip.
    let half = [0, 1].map(|i| {
        let across = normal[i].abs() > 0.5;
        let margin = if across { 0.05 } else { 0.1 * extent + 0.3 };
        0.5 * (hi[i] - lo[i]) + margin
    });
    floor.pose.pos = [
        0.5 * (lo[0] + hi[0]),
        0.5 * (lo[1] + hi[1]),
        floor.pose.pos[2],
    ];
    floor.visual.shape = GeomShape::Plane { half_extents: half };
    floor.visual.rgba = [0.16, 0.17, 0.19, 1.0];
}

impl RunRecorder {
    /// The URL a live recording streams to (see [`Recorder::live_url`]).
    pub fn live_url(&self) -> Option<&str> {
        self.rec.live_url()
    }

    fn keep(&mut self, r: Result<(), RecordError>) {
        if let Err(e) = r {
            self.error.get_or_insert(e);
        }
    }

    /// Gives the `controllers` their colours in this order, writes the legend,
    /// and sends the blueprint: `user`'s if given (see
    /// [`drcbf_record::read_blueprint_file`]), else the default one. Call it
    /// before the episodes; without it, [`RunRecorder::finish`] sends the default
    /// blueprint of the controllers that ran.
    pub fn start(
        &mut self,
        controllers: &[String],
        user: Option<BlueprintMessages>,
    ) -> Result<(), RecordError> {
        self.rec.register_controllers(controllers)?;
        for c in controllers {
            self.add_controller(c);
        }
        self.log_legend()?;
        let blueprint = match user {
            Some(b) => b,
            None => self.default_blueprint()?,
        };
        self.rec.send_blueprint(blueprint);
        self.blueprint_sent = true;
        Ok(())
    }

    fn add_controller(&mut self, controller: &str) {
        if !self.layout.controllers.iter().any(|c| c == controller) {
            self.layout.controllers.push(controller.to_owned());
            self.legend_rows
                .push((controller.to_owned(), "running | | ".to_owned()));
        }
    }

    fn default_blueprint(&self) -> Result<BlueprintMessages, RecordError> {
        self.layout.blueprint()
    }

    fn log_legend(&self) -> Result<(), RecordError> {
        let mut md = format!(
            "{}\n\n| colour | controller | outcome | min clearance | steps P_true > 1 − α |\n|---|---|---|---|---|\n",
            self.legend_head
        );
        for (c, outcome) in &self.legend_rows {
            let (colour, _) = self.rec.colour_of(c);
            md.push_str(&format!("| {colour} | `{c}` | {outcome} |\n"));
        }
        md.push_str(
            "\nOne colour per controller (robot, path, series, events). \
             Thin light lines: nominal u, risk-program µs. Grey: 0 and ε. \
             Rings: each obstacle's noisy band (±2σ).",
        );
        self.rec.log_legend(&md)
    }

    /// Logs the reference lines at this thread's current time.
    fn log_limits(&mut self) {
        let r = self
            .rec
            .log_limit(paths::LIMIT_ZERO, "0", 0.0)
            .and_then(|()| match self.premise_epsilon {
                Some(e) => self
                    .rec
                    .log_limit(paths::LIMIT_EPSILON, &format!("ε = {e}"), e),
                None => Ok(()),
            });
        self.keep(r);
    }

    /// Ends the recording incomplete: a saved file is kept as
    /// `<stem>.incomplete.rrd` (returned), never at the output path.
    pub fn abandon(self) -> Option<PathBuf> {
        self.rec.abandon()
    }

    /// Flushes the recording (renaming a saved file into place) and reports the
    /// first logging error, if any.
    pub fn finish(self) -> Result<Option<PathBuf>, RecordError> {
        if let Some(e) = self.error {
            let _ = self.rec.abandon();
            return Err(e);
        }
        if !self.blueprint_sent {
            match self.default_blueprint() {
                Ok(b) => self.rec.send_blueprint(b),
                Err(e) => {
                    let _ = self.rec.abandon();
                    return Err(e);
                }
            }
        }
        self.rec.finish()
    }

    /// The step's events: a change of QP status (relaxed, fallback), saturation,
    /// stuck and moving again, collisions.
    fn log_step_events(&mut self, v: &StepView<'_>, status: &FilterStatus) {
        let code = status.code();
        let prev = self.last_status.insert(v.controller.to_owned(), code);
        if prev != Some(code) {
            match status {
                FilterStatus::Relaxed { max_slack } => {
                    let r = self.rec.log_event(
                        v.controller,
                        EventLevel::Warn,
                        &format!(
                            "t = {:.2} s: barrier rows relaxed (max slack {max_slack:.3e})",
                            v.time_secs
                        ),
                    );
                    self.keep(r);
                }
                FilterStatus::Fallback { reason } => {
                    let r = self.rec.log_event(
                        v.controller,
                        EventLevel::Warn,
                        &format!(
                            "t = {:.2} s: fallback to the clamped nominal: {reason}",
                            v.time_secs
                        ),
                    );
                    self.keep(r);
                }
                _ => {}
            }
        }
        let was = self
            .saturated
            .insert(v.controller.to_owned(), v.saturated)
            .unwrap_or(false);
        if v.saturated && !was {
            let r = self.rec.log_event(
                v.controller,
                EventLevel::Warn,
                &format!("t = {:.2} s: control saturated at ctrlrange", v.time_secs),
            );
            self.keep(r);
        }
        // A stuck event is logged once, when the detector fires (the stuck time after
        // the stall began), and once more when the robot moves again.
        let changed = match v.stuck_since {
            Some(_) => self.stuck.insert(v.controller.to_owned()),
            None => self.stuck.remove(v.controller),
        };
        match v.stuck_since {
            Some(since) if changed => {
                let r = self.rec.log_event(
                    v.controller,
                    EventLevel::Warn,
                    &format!(
                        "t = {:.2} s: stuck (speed below the threshold since t = {since:.2} s)",
                        v.time_secs
                    ),
                );
                self.keep(r);
            }
            None if changed => {
                let r = self.rec.log_event(
                    v.controller,
                    EventLevel::Info,
                    &format!("t = {:.2} s: moving again", v.time_secs),
                );
                self.keep(r);
            }
            _ => {}
        }
        if !v.contacts.is_empty() {
            let r = self.rec.log_event(
                v.controller,
                EventLevel::Error,
                &format!(
                    "t = {:.2} s: collision with {}",
                    v.time_secs,
                    v.contacts.join(", ")
                ),
            );
            self.keep(r);
        }
    }
}

impl Observer for RunRecorder {
    fn on_start(&mut self, controller: &str, plant: &Plant) {
        if !self.scene_logged {
            let r = self.rec.log_scene_static(&self.scene);
            self.keep(r);
            self.scene_logged = true;
        }
        if !self.layout.controllers.iter().any(|c| c == controller) {
            self.add_controller(controller);
            let r = self.log_legend();
            self.keep(r);
        }
        let views = plant.geoms();
        // Every drawn geom gets an entity, so each step's poses match them; a
        // mesh whose data cannot be read (never, for a compiled model) would be an
        // empty mesh rather than a missing pose.
        let geoms: Vec<GeomVisual> = robot_geoms(&views)
            .map(|g| GeomVisual {
                name: geom_name(g),
                shape: shape_of(g, plant.shared()).unwrap_or(GeomShape::Mesh {
                    vertices: Vec::new(),
                    triangles: Vec::new(),
                }),
                rgba: g.info.rgba,
            })
            .collect();
        let r = self.rec.log_robot_geoms_static(controller, &geoms);
        self.keep(r);
    }

    fn on_step(&mut self, v: &StepView<'_>) {
        let status = v.diag.status.clone().unwrap_or(FilterStatus::Unfiltered);
        let rec = step_record(v, &status);
        let r = self.rec.log_step(v.controller, &rec);
        self.keep(r);
        if v.step == 0 {
            self.log_limits();
        }
        self.log_step_events(v, &status);
    }

    fn on_end(&mut self, controller: &str, s: &EpisodeSummary) {
        // The last step's time is still this thread's: the lines end there.
        self.log_limits();
        if let Some(row) = self.legend_rows.iter_mut().find(|(c, _)| c == controller) {
            row.1 = format!(
                "{} | {:.3} m | {}",
                s.outcome.as_str(),
                s.min_clearance_m,
                s.steps_violating
            );
        }
        let r = self.log_legend();
        self.keep(r);
        let level = match s.outcome {
            drcbf_sim::episode::Outcome::Goal | drcbf_sim::episode::Outcome::Timeout => {
                EventLevel::Info
            }
            _ => EventLevel::Error,
        };
        let r = self.rec.log_event(
            controller,
            level,
            &format!(
                "episode end: {} ({}); min clearance {:.3} m; steps violating {}",
                s.outcome.as_str(),
                s.reason,
                s.min_clearance_m,
                s.steps_violating
            ),
        );
        self.keep(r);
    }
}

/// The recorder's plain-data view of one step.
fn step_record(v: &StepView<'_>, status: &FilterStatus) -> StepRecord {
    let d = v.diag;
    let kind = v.plant.kind();
    let views = v.plant.geoms();
    let poses: Vec<Pose> = robot_geoms(&views)
        .map(|g| Pose {
            pos: g.pos,
            mat: g.mat,
        })
        .collect();
    StepRecord {
        step: v.step as i64,
        time_secs: v.time_secs,
        obstacles: d
            .obstacles
            .iter()
            .enumerate()
            .map(|(j, o)| ObstacleStep {
                name: o.name.clone(),
                h: o.h,
                risk: Some(o.risk),
                row_value: o.row_value,
                var: o.var,
                w1_to_samples: v
                    .premise
                    .get(j)
                    .map(|p| p.w1_to_samples)
                    .filter(|w| w.is_finite()),
                premise_held: v.premise.get(j).map(|p| p.holds),
                slack: o.condition,
                active: o.active,
                relaxation: o.slack,
            })
            .collect(),
        u_nom: d.u_nom.clone(),
        u: d.u.clone(),
        delta: Some(d.delta),
        qp_status_code: status.code() as i64,
        qp_status: match status {
            FilterStatus::Optimal => "optimal".to_owned(),
            FilterStatus::Relaxed { .. } => "relaxed".to_owned(),
            FilterStatus::Fallback { .. } => "fallback".to_owned(),
            FilterStatus::Unfiltered => "unfiltered".to_owned(),
        },
        risk_solve_time_us: Some(d.risk_time.as_secs_f64() * 1e6),
        qp_solve_time_us: d.qp_time.as_secs_f64() * 1e6,
        robot_geom_poses: poses,
        // An MJCF robot's trail is its guarded point in 3-D (a quadrotor's dive under
        // a sphere shows); the built-in robots' stays on their plane of motion.
        robot_position: if kind == Robot::Mjcf {
            v.guarded_point
        } else {
            lift(kind, kind.plane_to_world(v.position))
        },
        guarded_point: Some(v.guarded_point),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scene() -> Scene {
        let placed = |name: &str, shape, pos| PlacedGeom {
            visual: GeomVisual {
                name: name.to_owned(),
                shape,
                rgba: [0.8; 4],
            },
            pose: Pose::from_position(pos),
        };
        Scene {
            // The built-in models' floor: 10 m half sizes.
            floor: Some(placed(
                "floor",
                GeomShape::Plane {
                    half_extents: [10.0, 10.0],
                },
                [0.0; 3],
            )),
            obstacles: vec![placed(
                "obstacle_0",
                GeomShape::Cylinder {
                    radius: 0.4,
                    half_length: 0.25,
                },
                [1.6, 1.4, 0.25],
            )],
            goal: Some(Goal {
                position: [3.0, 3.0, 0.0],
                radius_m: 0.1,
            }),
            ..Scene::default()
        }
    }

    #[test]
    fn the_floor_covers_the_start_obstacles_and_goal_with_a_margin_not_20_m() {
        let mut s = scene();
        fit_floor(&mut s, [0.0; 3], [0.0, 0.0, 1.0]);
        let floor = s.floor.expect("floor");
        let GeomShape::Plane { half_extents } = floor.visual.shape else {
            panic!("{:?}", floor.visual.shape)
        };
        for (i, half) in half_extents.iter().enumerate() {
            let (lo, hi) = (floor.pose.pos[i] - half, floor.pose.pos[i] + half);
            // Start at 0, goal at 3.1 with its tolerance, a margin of 0.1·3.1 + 0.3.
            assert!(lo < -0.3 && lo > -1.0, "axis {i}: from {lo}");
            assert!(hi > 3.4 && hi < 4.2, "axis {i}: to {hi}");
        }
        assert_eq!(floor.pose.pos[2], 0.0, "its height stays");
    }

    #[test]
    fn seen_from_the_side_the_floor_is_a_narrow_strip() {
        // The quadcopter's plane of motion is x-z: the scene is thin in y.
        let mut s = scene();
        s.obstacles[0].pose.pos = [1.6, 0.0, 1.4];
        s.goal = Some(Goal {
            position: [3.0, 0.0, 3.0],
            radius_m: 0.1,
        });
        fit_floor(&mut s, [0.0; 3], [0.0, 1.0, 0.0]);
        let Some(GeomShape::Plane { half_extents }) = s.floor.map(|f| f.visual.shape) else {
            panic!("no floor plane")
        };
        assert!(half_extents[0] > 1.8, "{half_extents:?}");
        // Across the plane of motion only the scene's depth and 5 cm.
        assert!(half_extents[1] < 1.0, "{half_extents:?}");
    }
}
