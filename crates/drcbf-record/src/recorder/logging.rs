//! The `log_*` helpers of the [`Recorder`]: plain data (scene, robot geoms, steps,
//! events, legend, reference lines) turned into Rerun archetypes at [`paths`].

use crate::rerun::{
    components::TextLogLevel, Clear, EntityPath, LineStrips3D, Points3D, Scalars, SeriesLines,
    TextDocument, TextLog, Transform3D,
};

use super::style::{
    controller_colour, light, rgb, series_width, GOAL_RGB, LABEL_RGB, LIMIT_RGB, NOMINAL_WIDTH,
};
use super::{check_controller, state_of, ControllerState, Recorder};
use crate::convert::{self, Trail};
use crate::error::RecordError;
use crate::paths;
use crate::types::{EventLevel, GeomVisual, Scene, StepRecord};

fn level_of(level: EventLevel) -> TextLogLevel {
    TextLogLevel::from(match level {
        EventLevel::Debug => TextLogLevel::DEBUG,
        EventLevel::Info => TextLogLevel::INFO,
        EventLevel::Warn => TextLogLevel::WARN,
        EventLevel::Error => TextLogLevel::ERROR,
    })
}

impl Recorder {
    /// Logs the legend, a markdown document at `legend` (static: a later call
    /// replaces it).
    pub fn log_legend(&self, markdown: &str) -> Result<(), RecordError> {
        self.log_static(&paths::legend(), &TextDocument::from_markdown(markdown))
    }

    /// Logs a point of the reference line `plots/limits/<name>` at this thread's
    /// current time; a line needs a point at its first and its last step.
    /// `label` names it in the plot legend.
    pub fn log_limit(&self, name: &str, label: &str, value: f64) -> Result<(), RecordError> {
        let entity = paths::limit(name);
        let new = self
            .limits_styled
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .insert(name.to_owned());
        if new {
            let style = SeriesLines::new()
                .with_names([label])
                .with_colors([rgb(LIMIT_RGB)])
                .with_widths([NOMINAL_WIDTH]);
            self.log_static(&entity, &style)?;
        }
        self.log(&entity, &Scalars::single(value))
    }

    /// Logs the static scene: floor, obstacles (world frame), their noise bands
    /// (two rings each), goal and reference path.
    pub fn log_scene_static(&self, scene: &Scene) -> Result<(), RecordError> {
        if let Some(floor) = &scene.floor {
            let shape = convert::shape_archetype(
                &floor.visual.shape,
                floor.visual.rgba,
                Some(&floor.pose),
                None,
            );
            self.log_shape(&paths::floor(), shape)?;
        }
        // The plane's normal (towards the viewer): the bands carry it.
        let normal = scene.bands.first().map_or([0.0, 0.0, 1.0], |b| b.normal);
        let lift = |p: [f64; 3], d: f64| [0, 1, 2].map(|i| p[i] + d * normal[i]);
        for obstacle in scene.obstacles.iter().chain(&scene.walls) {
            let shape = convert::shape_archetype(
                &obstacle.visual.shape,
                obstacle.visual.rgba,
                Some(&obstacle.pose),
                None,
            );
            let name = &obstacle.visual.name;
            self.log_shape(&paths::obstacle(name), shape)?;
            // The name on a dark point in front of the obstacle (it was written on
            // the red shape in red).
            let at = lift(obstacle.pose.pos, 0.25);
            let label = Points3D::new([convert::vec3(at)])
                .with_radii([0.015])
                .with_colors([rgb(LABEL_RGB)])
                .with_labels([name.as_str()]);
            self.log_static(&paths::obstacle_label(name), &label)?;
            self.row_anchors
                .lock()
                .unwrap_or_else(std::sync::PoisonError::into_inner)
                .insert(name.clone(), lift(obstacle.pose.pos, 0.35));
        }
        for band in &scene.bands {
            let rings = LineStrips3D::new([
                convert::ring(band.center, band.inner_radius_m, band.normal),
                convert::ring(band.center, band.outer_radius_m, band.normal),
            ])
            .with_colors([convert::color(band.rgba)])
            .with_radii([0.005]);
            self.log_static(&paths::obstacle_band(&band.obstacle), &rings)?;
        }
        if let Some(goal) = &scene.goal {
            // A ring of the goal's tolerance on the plane and a pole out of it, so
            // the goal stays visible under a robot standing on it (a disc at the
            // robot's height was hidden by it), labelled at the pole's tip.
            let r = goal.radius_m.max(0.02);
            let tip = lift(goal.position, (4.0 * r).max(0.3));
            let marks = LineStrips3D::new([
                convert::ring(goal.position, r, normal),
                vec![convert::vec3(goal.position), convert::vec3(tip)],
            ])
            .with_colors([rgb(GOAL_RGB)])
            .with_radii([0.01]);
            self.log_static(&paths::goal(), &marks)?;
            let label = Points3D::new([convert::vec3(tip)])
                .with_radii([0.025])
                .with_colors([rgb(GOAL_RGB)])
                .with_labels(["goal"]);
            self.log_static(&paths::goal_label(), &label)?;
        }
        if !scene.reference.is_empty() {
            let strip: Vec<[f32; 3]> = scene.reference.iter().copied().map(convert::vec3).collect();
            let line = LineStrips3D::new([strip])
                .with_colors([crate::rerun::Color::from_unmultiplied_rgba(
                    200, 200, 200, 160,
                )])
                .with_radii([0.004]);
            self.log_static(&paths::reference(), &line)?;
        }
        Ok(())
    }

    /// Logs a controller's robot geoms (shapes in their own frames), once, in
    /// the controller's colour: the first geom (the body) in it and labelled
    /// with the controller's name, the others (accents) in a lighter tone; the
    /// geoms' own colours are not used, so robots of different controllers
    /// differ. Each [`StepRecord::robot_geom_poses`] then poses them, in this order.
    pub fn log_robot_geoms_static(
        &self,
        controller: &str,
        geoms: &[GeomVisual],
    ) -> Result<(), RecordError> {
        check_controller(controller)?;
        let (_, colour) = self.colour_of(controller);
        let mut entities = Vec::with_capacity(geoms.len());
        for (i, geom) in geoms.iter().enumerate() {
            let entity = paths::robot_geom(controller, &geom.name);
            let c = if i == 0 { colour } else { light(colour) };
            let rgba = [c[0], c[1], c[2]].map(|v| f32::from(v) / 255.0);
            let rgba = [rgba[0], rgba[1], rgba[2], geom.rgba[3]];
            let label = (i == 0).then_some(controller);
            let shape = convert::shape_archetype(&geom.shape, rgba, None, label);
            self.log_shape(&entity, shape)?;
            entities.push(entity);
        }
        state_of(&mut self.controllers(), controller).robot_geoms = entities;
        Ok(())
    }

    /// Logs one scalar, styling its series once (static `SeriesLines`: named
    /// `<controller> · <name>`, in the controller's colour, `nominal` ones
    /// lighter and thinner).
    fn log_scalar(
        &self,
        controller: &str,
        state: &mut ControllerState,
        entity: EntityPath,
        name: &str,
        nominal: bool,
        value: f64,
    ) -> Result<(), RecordError> {
        if !state.styled.contains(&entity) {
            let (_, colour) = controller_colour(state.colour);
            let (colour, width) = if nominal {
                (light(colour), NOMINAL_WIDTH)
            } else {
                (colour, series_width(state.colour))
            };
            let style = SeriesLines::new()
                .with_names([format!("{controller} · {name}")])
                .with_colors([rgb(colour)])
                .with_widths([width]);
            self.log_static(&entity, &style)?;
            state.styled.insert(entity.clone());
        }
        self.log(&entity, &Scalars::single(value))
    }

    /// Logs one control step of `controller`: sets the timelines, poses the
    /// robot geoms, extends the trajectory, and logs every plot series (the
    /// guarded point's coordinates among them). A QP
    /// status different from the previous step's is logged as a debug event.
    pub fn log_step(&self, controller: &str, step: &StepRecord) -> Result<(), RecordError> {
        check_controller(controller)?;
        self.set_time(step.step, step.time_secs);
        let mut controllers = self.controllers();
        let state = state_of(&mut controllers, controller);

        self.log_robot_poses(controller, state, step)?;
        self.log_trajectory(controller, state, step)?;
        self.log_obstacle_series(controller, state, step)?;
        self.log_input_series(controller, state, step)?;

        if state.last_qp_status.as_deref() != Some(step.qp_status.as_str()) {
            let text = match &state.last_qp_status {
                Some(previous) => format!("QP status {previous} → {}", step.qp_status),
                None => format!("QP status {}", step.qp_status),
            };
            state.last_qp_status = Some(step.qp_status.clone());
            drop(controllers);
            self.log_event(controller, EventLevel::Debug, &text)?;
        }
        Ok(())
    }

    /// Poses the robot geoms of `controller` for this step, in the order they
    /// were logged by [`Recorder::log_robot_geoms_static`].
    fn log_robot_poses(
        &self,
        controller: &str,
        state: &ControllerState,
        step: &StepRecord,
    ) -> Result<(), RecordError> {
        if step.robot_geom_poses.len() != state.robot_geoms.len() {
            return Err(RecordError::GeomCount {
                controller: controller.to_owned(),
                expected: state.robot_geoms.len(),
                got: step.robot_geom_poses.len(),
            });
        }
        for (entity, pose) in state.robot_geoms.iter().zip(&step.robot_geom_poses) {
            let transform = Transform3D::from_translation_mat3x3(
                convert::vec3(pose.pos),
                convert::mat3x3(&pose.mat),
            );
            self.log(entity, &transform)?;
        }
        Ok(())
    }

    /// Extends the trajectory strip of `controller` by this step's position.
    fn log_trajectory(
        &self,
        controller: &str,
        state: &mut ControllerState,
        step: &StepRecord,
    ) -> Result<(), RecordError> {
        let (_, colour) = controller_colour(state.colour);
        let max_points = self.trajectory_max_points;
        let strip = state
            .trail
            .get_or_insert_with(|| Trail::new(max_points))
            .push(convert::vec3(step.robot_position));
        self.log(
            &paths::trajectory(controller),
            &LineStrips3D::new([strip])
                .with_radii([0.01])
                .with_colors([rgb(colour)]),
        )
    }

    /// Logs the per-obstacle series of this step: h, R, the row value, the
    /// premise, VaR and the condition.
    fn log_obstacle_series(
        &self,
        controller: &str,
        state: &mut ControllerState,
        step: &StepRecord,
    ) -> Result<(), RecordError> {
        // Obstacles are told apart by name (and by when they peak), controllers
        // by colour.
        for o in &step.obstacles {
            let name = o.name.as_str();
            let series = [
                (paths::h(controller, name), "h", Some(o.h)),
                (paths::risk(controller, name), "R", o.risk),
                (paths::row_value(controller, name), "row value", o.row_value),
                (
                    paths::premise_w1(controller, name),
                    "W1 to samples",
                    o.w1_to_samples,
                ),
                (
                    paths::premise_held(controller, name),
                    "premise held",
                    o.premise_held.map(|h| f64::from(u8::from(h))),
                ),
                (paths::var(controller, name), "VaR", o.var),
                (paths::slack(controller, name), "condition", Some(o.slack)),
                (
                    paths::row_state(controller, name),
                    "row state",
                    Some(f64::from(o.row_state())),
                ),
            ];
            for (entity, what, value) in series {
                if let Some(v) = value {
                    self.log_scalar(
                        controller,
                        state,
                        entity,
                        &format!("{what} {name}"),
                        false,
                        v,
                    )?;
                }
            }
            self.log_row_mark(controller, state, o)?;
        }
        Ok(())
    }

    /// Marks the obstacle of a row that turned active or relaxed (in the
    /// controller's colour, labelled so), and clears the mark when it turns
    /// inactive; logged on changes only. An obstacle the scene did not draw gets
    /// no mark.
    fn log_row_mark(
        &self,
        controller: &str,
        state: &mut ControllerState,
        o: &crate::types::ObstacleStep,
    ) -> Result<(), RecordError> {
        let now = o.row_state();
        let before = state.row_states.insert(o.name.clone(), now).unwrap_or(0);
        if now == before {
            return Ok(());
        }
        let entity = paths::row_mark(controller, &o.name);
        if now == 0 {
            return self.log(&entity, &Clear::flat());
        }
        let anchor = self
            .row_anchors
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .get(&o.name)
            .copied();
        let Some(at) = anchor else { return Ok(()) };
        let (_, colour) = controller_colour(state.colour);
        let label = format!(
            "{controller}: {}",
            if now == 2 { "relaxed" } else { "active" }
        );
        let mark = Points3D::new([convert::vec3(at)])
            .with_radii([if now == 2 { 0.05 } else { 0.035 }])
            .with_colors([rgb(colour)])
            .with_labels([label]);
        self.log(&entity, &mark)
    }

    /// Logs the input series of this step: nominal and filtered inputs, δ, the
    /// QP status code, the solve times and the guarded point.
    fn log_input_series(
        &self,
        controller: &str,
        state: &mut ControllerState,
        step: &StepRecord,
    ) -> Result<(), RecordError> {
        let inputs = self.input_names();
        let input = |i: usize| inputs.get(i).cloned().unwrap_or_else(|| i.to_string());
        for (i, &v) in step.u_nom.iter().enumerate() {
            let name = format!("u_nom {}", input(i));
            self.log_scalar(
                controller,
                state,
                paths::u_nom(controller, i),
                &name,
                true,
                v,
            )?;
        }
        for (i, &v) in step.u.iter().enumerate() {
            let name = format!("u {}", input(i));
            self.log_scalar(controller, state, paths::u(controller, i), &name, false, v)?;
        }
        if let Some(delta) = step.delta {
            self.log_scalar(
                controller,
                state,
                paths::delta(controller),
                "δ",
                false,
                delta,
            )?;
        }
        let code = step.qp_status_code as f64;
        self.log_scalar(
            controller,
            state,
            paths::qp_status(controller),
            "QP status",
            false,
            code,
        )?;
        if let Some(t) = step.risk_solve_time_us {
            let entity = paths::solve_time_us_risk(controller);
            // Thin and light: the QP's time is the wide line of the same colour.
            self.log_scalar(controller, state, entity, "risk µs", true, t)?;
        }
        let (entity, t) = (paths::solve_time_us_qp(controller), step.qp_solve_time_us);
        self.log_scalar(controller, state, entity, "QP µs", false, t)?;
        if let Some(p) = step.guarded_point {
            for (axis, v) in ["x", "y", "z"].into_iter().zip(p) {
                let entity = paths::guarded_point(controller, axis);
                let name = format!("guarded point {axis}");
                self.log_scalar(controller, state, entity, &name, false, v)?;
            }
        }
        Ok(())
    }

    /// Logs an event (fallback, collision, saturation, episode end and its
    /// reason, …) to `events/<controller>` at this thread's current time.
    pub fn log_event(
        &self,
        controller: &str,
        level: EventLevel,
        text: &str,
    ) -> Result<(), RecordError> {
        check_controller(controller)?;
        let (_, colour) = self.colour_of(controller);
        self.log(
            &paths::events(controller),
            &TextLog::new(text)
                .with_level(level_of(level))
                .with_color(rgb(colour)),
        )
    }
}
