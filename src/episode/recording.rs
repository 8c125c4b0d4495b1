//! The closed loop's Rerun observer: copies each step into [`crate::record`]'s plain
//! data types. The first error is kept and returned by [`RunRecorder::finish`].

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use crate::episode::{EpisodeSummary, Observer, StepView};
use crate::filter::FilterStatus;
use crate::record::{
    EventLevel, GeomShape, GeomVisual, Goal, NoiseBand, ObstacleStep, PlacedGeom, Pose,
    RecordConfig, RecordError, RecordSink, Recorder, Scene, StepRecord,
};
use crate::scenario::Scenario;
use crate::sim::{self, GeomView, Plant, SharedModel};

/// Records every controller of a run into one recording.
pub struct RunRecorder {
    rec: Recorder,
    scene: Scene,
    scene_logged: bool,
    error: Option<RecordError>,
    saturated: HashMap<String, bool>,
    last_status: HashMap<String, i32>,
}

/// Opens the recorder the CLI flags ask for (`None` when none is asked).
pub fn open(
    scn: &Scenario,
    shared: &SharedModel,
    save: Option<&Path>,
    connect: Option<&str>,
    spawn: bool,
) -> Result<Option<RunRecorder>, RecordError> {
    let sink = match (save, connect, spawn) {
        (Some(p), _, _) => RecordSink::Save(PathBuf::from(p)),
        (None, Some(url), _) => RecordSink::Connect((!url.is_empty()).then(|| url.to_owned())),
        (None, None, true) => RecordSink::Spawn,
        (None, None, false) => return Ok(None),
    };
    let rec = Recorder::from_config(
        &RecordConfig::from_sink(sink).with_application_id(format!("drcbf-{}", scn.name)),
    )?;
    Ok(Some(RunRecorder {
        rec,
        scene: scene_of(scn, shared),
        scene_logged: false,
        error: None,
        saturated: HashMap::new(),
        last_status: HashMap::new(),
    }))
}

fn shape_of(v: &GeomView<'_>) -> Option<GeomShape> {
    let s = v.info.size;
    Some(match v.info.shape {
        sim::GeomShape::Box => GeomShape::Box { half_extents: s },
        sim::GeomShape::Sphere => GeomShape::Sphere { radius: s[0] },
        sim::GeomShape::Ellipsoid => GeomShape::Ellipsoid { half_extents: s },
        sim::GeomShape::Capsule => GeomShape::Capsule {
            radius: s[0],
            half_length: s[1],
        },
        sim::GeomShape::Cylinder => GeomShape::Cylinder {
            radius: s[0],
            half_length: s[1],
        },
        sim::GeomShape::Plane => GeomShape::Plane {
            half_extents: [
                if s[0] > 0.0 { s[0] } else { 10.0 },
                if s[1] > 0.0 { s[1] } else { 10.0 },
            ],
        },
        _ => return None,
    })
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
            let Some(shape) = shape_of(&g) else { continue };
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
            if g.info.is_obstacle {
                scene.obstacles.push(placed);
            } else if !g.info.is_robot
                && matches!(g.info.shape, sim::GeomShape::Plane)
                && scene.floor.is_none()
            {
                scene.floor = Some(placed);
            }
        }
    }
    // Noisy band of the robot's centre: where ρ² − d² + w = 0 for |w| ≤ 2σ of the
    // controller's noise, ρ the obstacle radius grown by the robot's.
    let two_sigma = 2.0 * scn.controller_noise.std_dev();
    let grow = shared.robot_radius_m();
    for o in shared.obstacles() {
        let r2 = (o.radius_m + grow).powi(2);
        scene.bands.push(NoiseBand {
            obstacle: o.name.clone(),
            center: kind.plane_to_world(o.centre),
            inner_radius_m: (r2 - two_sigma).max(0.0).sqrt(),
            outer_radius_m: (r2 + two_sigma).sqrt(),
            rgba: [1.0, 0.6, 0.2, 0.5],
        });
    }
    if let Some(g) = &scn.goal {
        scene.goal = Some(Goal {
            position: kind.plane_to_world([g.state[0], g.state[1]]),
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
    scene
}

impl RunRecorder {
    fn keep(&mut self, r: Result<(), RecordError>) {
        if let Err(e) = r {
            self.error.get_or_insert(e);
        }
    }

    /// Ends the recording incomplete (a saved file stays at its `.partial` path).
    pub fn abandon(self) {
        self.rec.abandon();
    }

    /// Flushes the recording (renaming a saved file into place) and reports the
    /// first logging error, if any.
    pub fn finish(self) -> Result<Option<PathBuf>, RecordError> {
        if let Some(e) = self.error {
            self.rec.abandon();
            return Err(e);
        }
        self.rec.finish()
    }
}

impl Observer for RunRecorder {
    fn on_start(&mut self, controller: &str, plant: &Plant) {
        if !self.scene_logged {
            let r = self.rec.log_scene_static(&self.scene);
            self.keep(r);
            self.scene_logged = true;
        }
        let geoms: Vec<GeomVisual> = plant
            .geoms()
            .iter()
            .filter(|g| g.info.is_robot)
            .filter_map(|g| {
                shape_of(g).map(|shape| GeomVisual {
                    name: geom_name(g),
                    shape,
                    rgba: g.info.rgba,
                })
            })
            .collect();
        let r = self.rec.log_robot_geoms_static(controller, &geoms);
        self.keep(r);
    }

    fn on_step(&mut self, v: &StepView<'_>) {
        let d = v.diag;
        let status = d.status.clone().unwrap_or(FilterStatus::Unfiltered);
        let kind = v.plant.kind();
        let poses: Vec<Pose> = v
            .plant
            .geoms()
            .iter()
            .filter(|g| g.info.is_robot && shape_of(g).is_some())
            .map(|g| Pose {
                pos: g.pos,
                mat: g.mat,
            })
            .collect();
        let rec = StepRecord {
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
                })
                .collect(),
            u_nom: d.u_nom.clone(),
            u: d.u.clone(),
            delta: Some(d.delta),
            qp_status_code: status.code() as i64,
            qp_status: match &status {
                FilterStatus::Optimal => "optimal".to_owned(),
                FilterStatus::Relaxed { .. } => "relaxed".to_owned(),
                FilterStatus::Fallback { .. } => "fallback".to_owned(),
                FilterStatus::Unfiltered => "unfiltered".to_owned(),
            },
            risk_solve_time_us: Some(d.risk_time.as_secs_f64() * 1e6),
            qp_solve_time_us: d.qp_time.as_secs_f64() * 1e6,
            robot_geom_poses: poses,
            robot_position: kind.plane_to_world([v.state[0], v.state[1]]),
        };
        let r = self.rec.log_step(v.controller, &rec);
        self.keep(r);
        let code = status.code();
        let prev = self.last_status.insert(v.controller.to_owned(), code);
        if prev != Some(code) {
            match &status {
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

    fn on_end(&mut self, controller: &str, s: &EpisodeSummary) {
        let level = match s.outcome {
            crate::episode::Outcome::Goal | crate::episode::Outcome::Timeout => EventLevel::Info,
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
