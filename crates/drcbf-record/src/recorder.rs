//! The [`Recorder`]: a Rerun recording stream plus the small `log_*` helpers.

use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};
use std::sync::{Mutex, MutexGuard};
use std::time::Duration;

use rerun::{
    components::TextLogLevel, EntityPath, LineStrips3D, Points3D, RecordingStream,
    RecordingStreamBuilder, Scalars, SeriesLines, TextDocument, TextLog, Transform3D,
    ViewCoordinates,
};

use super::blueprint::BlueprintMessages;
use super::convert::{self, ShapeArchetype, Trail};
use super::error::RecordError;
use super::paths;
use super::types::{EventLevel, GeomVisual, Scene, StepRecord};

/// Default application id of drcbf recordings.
pub const DEFAULT_APPLICATION_ID: &str = "drcbf";

/// Default number of points kept per trajectory strip; see [`RecordConfig::trajectory_max_points`].
pub const DEFAULT_TRAJECTORY_MAX_POINTS: usize = 512;

/// How long [`Recorder::finish`] waits for a live viewer to take the recording.
pub const LIVE_FLUSH_TIMEOUT: Duration = Duration::from_secs(20);

/// Where a recording goes (the CLI's `--save`, `--connect`, `--spawn`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RecordSink {
    /// Write an `.rrd` file. Data goes to `<path>.partial-<pid>` beside it and is
    /// renamed to `path` only by [`Recorder::finish`], so a file at `path` is
    /// always a complete recording.
    Save(PathBuf),
    /// Stream to a running viewer over gRPC; `None` uses
    /// [`rerun::DEFAULT_CONNECT_URL`] (`rerun+http://127.0.0.1:9876/proxy`).
    /// Rerun buffers until the viewer answers, so a missing viewer is not an
    /// error at construction; [`Recorder::finish`] then fails with
    /// [`RecordError::Flush`] after Rerun's connection timeout (about 5 s).
    Connect(Option<String>),
    /// Spawn the `rerun` viewer from `PATH` (or reuse one on the default port)
    /// and stream to it.
    Spawn,
    /// Keep everything in memory (tests); read it with [`Recorder::memory_rrd_bytes`].
    Memory,
}

/// How to open a recording.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecordConfig {
    /// Where the data goes.
    pub sink: RecordSink,
    /// Rerun application id (groups recordings in the viewer).
    pub application_id: String,
    /// Recording id; processes that pass the same id log into one recording.
    /// `None`: a fresh random id.
    pub recording_id: Option<String>,
    /// Most points kept in each `world/<controller>/trajectory` strip; beyond
    /// it the strip is thinned (every other point dropped), so the per-step
    /// cost stays bounded on long episodes.
    pub trajectory_max_points: usize,
}

impl RecordConfig {
    /// A configuration for `sink` with the defaults.
    pub fn from_sink(sink: RecordSink) -> Self {
        Self {
            sink,
            application_id: DEFAULT_APPLICATION_ID.to_owned(),
            recording_id: None,
            trajectory_max_points: DEFAULT_TRAJECTORY_MAX_POINTS,
        }
    }

    /// Sets the application id.
    pub fn with_application_id(mut self, application_id: impl Into<String>) -> Self {
        self.application_id = application_id.into();
        self
    }

    /// Sets the recording id, to share one recording between processes.
    pub fn with_recording_id(mut self, recording_id: impl Into<String>) -> Self {
        self.recording_id = Some(recording_id.into());
        self
    }

    /// Sets the trajectory point budget (at least 2).
    pub fn with_trajectory_max_points(mut self, max_points: usize) -> Self {
        self.trajectory_max_points = max_points;
        self
    }
}

/// What happens to the data when the recording finishes.
enum Output {
    File { path: PathBuf, partial: PathBuf },
    Memory(rerun::sink::MemorySinkStorage),
    Live,
}

/// Per-controller state: its colour, what has been styled, the trail, the geoms.
#[derive(Default)]
struct ControllerState {
    /// Index into [`CONTROLLER_COLOURS`]: the order the controller was first seen.
    colour: usize,
    /// Plot entities whose static `SeriesLines` style has been logged.
    styled: HashSet<EntityPath>,
    trail: Option<Trail>,
    robot_geoms: Vec<EntityPath>,
    last_qp_status: Option<String>,
}

/// A Rerun recording of drcbf runs.
///
/// All methods take `&self`, and the recorder is `Sync`: several controllers
/// may log from their own threads. Time is per thread in Rerun, so each thread's
/// [`Recorder::log_step`] sets its own `step` and `sim_time`.
///
/// For [`RecordSink::Save`], call [`Recorder::finish`] at the end: dropping the
/// recorder without it leaves the data in the `.partial-<pid>` file and never
/// creates the output file.
pub struct Recorder {
    stream: RecordingStream,
    output: Output,
    trajectory_max_points: usize,
    controllers: Mutex<HashMap<String, ControllerState>>,
    /// Reference lines whose static style has been logged.
    limits_styled: Mutex<HashSet<String>>,
    /// Names of the control inputs, for the series names (`u vx`); index
    /// numbers when not given.
    input_names: Mutex<Vec<String>>,
    application_id: rerun::ApplicationId,
}

/// The state of `controller`, created with the next colour on first use.
fn state_of<'a>(
    map: &'a mut HashMap<String, ControllerState>,
    controller: &str,
) -> &'a mut ControllerState {
    let next = map.len();
    map.entry(controller.to_owned())
        .or_insert_with(|| ControllerState {
            colour: next,
            ..ControllerState::default()
        })
}

/// Colours of the controllers, by their index in the comparison, with the
/// names the legend gives them: Tableau 10 without its red and grey, which the
/// obstacles and the floor use, so a controller never looks like the scene.
pub const CONTROLLER_COLOURS: [(&str, [u8; 3]); 8] = [
    ("blue", [31, 119, 180]),
    ("orange", [255, 127, 14]),
    ("green", [44, 160, 44]),
    ("purple", [148, 103, 189]),
    ("pink", [227, 119, 194]),
    ("brown", [140, 86, 75]),
    ("olive", [188, 189, 34]),
    ("cyan", [23, 190, 207]),
];

/// Name and RGB of the colour of the `index`-th controller (cycled past 8).
pub fn controller_colour(index: usize) -> (&'static str, [u8; 3]) {
    CONTROLLER_COLOURS[index % CONTROLLER_COLOURS.len()]
}

fn rgb(c: [u8; 3]) -> rerun::Color {
    rerun::Color::from_rgb(c[0], c[1], c[2])
}

/// `c` mixed halfway with white: the controller's secondary tone (robot
/// accents, nominal inputs).
fn light(c: [u8; 3]) -> [u8; 3] {
    c.map(|v| ((u16::from(v) + 255) / 2) as u8)
}

/// Line widths of the series: the filtered input and every other quantity
/// drawn wider than the nominal input it overlays.
const SERIES_WIDTH: f32 = 2.0;
const NOMINAL_WIDTH: f32 = 1.0;

/// Colour of the goal: gold, no controller's.
const GOAL_RGB: [u8; 3] = [255, 205, 40];

/// Colour of the reference lines (0, ε).
const LIMIT_RGB: [u8; 3] = [170, 170, 170];

/// The in-progress file for `path`: same folder, so the final rename stays on
/// one file system and is atomic.
fn partial_path(path: &Path) -> Option<PathBuf> {
    let name = path.file_name()?;
    let mut partial = name.to_os_string();
    partial.push(format!(".partial-{}", std::process::id()));
    Some(path.with_file_name(partial))
}

/// Checks that a recording can be written at `path` and returns its
/// in-progress file, created empty. Runs before the episode, so a bad path
/// fails at the door.
fn prepare_output(path: &Path) -> Result<(PathBuf, PathBuf), RecordError> {
    let bad = |reason| RecordError::OutputPath {
        path: path.to_owned(),
        reason,
    };
    // A link is written through and a device or FIFO refused: the final rename
    // must replace only a regular file (as root, `/dev/null` would become one).
    let path = &drcbf_core::fsio::resolve_output(path)?;
    let partial = partial_path(path).ok_or_else(|| bad("the path has no file name"))?;
    if path.is_dir() {
        return Err(bad("a folder is in the way"));
    }
    let parent = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    if !parent.is_dir() {
        return Err(bad("its folder does not exist"));
    }
    sweep_stale_partials(path);
    std::fs::File::create(&partial).map_err(|source| RecordError::Unwritable {
        path: path.to_owned(),
        partial: partial.clone(),
        source,
    })?;
    Ok((path.clone(), partial))
}

/// Removes `<name>.partial-<pid>` files of `path` whose process no longer runs
/// (a run killed with `-9`): nothing else can ever complete them.
fn sweep_stale_partials(path: &Path) {
    let (Some(name), Some(dir)) = (path.file_name(), path.parent()) else {
        return;
    };
    let dir = if dir.as_os_str().is_empty() {
        Path::new(".")
    } else {
        dir
    };
    let prefix = format!("{}.partial-", name.to_string_lossy());
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let file = e.file_name().to_string_lossy().into_owned();
        let pid = file
            .strip_prefix(&prefix)
            .and_then(|p| p.parse::<u32>().ok());
        if let Some(pid) = pid {
            if pid != std::process::id() && !Path::new(&format!("/proc/{pid}")).exists() {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }
}

/// Where an abandoned recording of `path` is kept: `<stem>.incomplete.rrd`, a
/// name that cannot be mistaken for the finished file and that the viewer opens.
pub fn incomplete_path(path: &Path) -> PathBuf {
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "recording".to_owned());
    path.with_file_name(format!("{stem}.incomplete.rrd"))
}

fn level_of(level: EventLevel) -> TextLogLevel {
    TextLogLevel::from(match level {
        EventLevel::Debug => TextLogLevel::DEBUG,
        EventLevel::Info => TextLogLevel::INFO,
        EventLevel::Warn => TextLogLevel::WARN,
        EventLevel::Error => TextLogLevel::ERROR,
    })
}

fn check_controller(name: &str) -> Result<(), RecordError> {
    if paths::RESERVED_WORLD_CHILDREN.contains(&name) || name == paths::LIMITS {
        return Err(RecordError::ReservedController {
            name: name.to_owned(),
        });
    }
    Ok(())
}

impl Recorder {
    /// Opens a recording as configured.
    ///
    /// Errors: [`RecordError::OutputPath`] / [`RecordError::Unwritable`] (naming
    /// the path) when a file cannot be written there, [`RecordError::Spawn`]
    /// when no viewer can be started, [`RecordError::Stream`] otherwise.
    pub fn from_config(config: &RecordConfig) -> Result<Self, RecordError> {
        let application_id =
            rerun::ApplicationId::try_new(config.application_id.clone()).map_err(|e| {
                RecordError::ApplicationId {
                    id: config.application_id.clone(),
                    message: e.to_string(),
                }
            })?;
        // A sink was asked for explicitly (--save, --connect, --spawn), so the
        // `RERUN=off` environment switch must not silently produce an empty file.
        let mut builder = RecordingStreamBuilder::new(application_id.clone()).enabled(true);
        if let Some(id) = &config.recording_id {
            builder = builder.recording_id(id.clone());
        }
        let stream_err = |sink: String| {
            move |e: rerun::RecordingStreamError| RecordError::Stream {
                sink,
                source: Box::new(e),
            }
        };
        let (stream, output) = match &config.sink {
            RecordSink::Save(path) => {
                let (path, partial) = prepare_output(path)?;
                let stream = builder
                    .save(&partial)
                    .map_err(stream_err(format!("file {}", partial.display())))?;
                (stream, Output::File { path, partial })
            }
            RecordSink::Connect(url) => {
                let url = url.as_deref().unwrap_or(rerun::DEFAULT_CONNECT_URL);
                let stream = builder
                    .connect_grpc_opts(url)
                    .map_err(stream_err(format!("connect to {url}")))?;
                (stream, Output::Live)
            }
            RecordSink::Spawn => {
                let stream = builder.spawn().map_err(|e| RecordError::Spawn {
                    source: Box::new(e),
                })?;
                (stream, Output::Live)
            }
            RecordSink::Memory => {
                let (stream, storage) =
                    builder.memory().map_err(stream_err("memory".to_owned()))?;
                (stream, Output::Memory(storage))
            }
        };
        let recorder = Self {
            stream,
            output,
            trajectory_max_points: config.trajectory_max_points,
            controllers: Mutex::new(HashMap::new()),
            limits_styled: Mutex::new(HashSet::new()),
            input_names: Mutex::new(Vec::new()),
            application_id,
        };
        recorder.log_static(&paths::world(), &ViewCoordinates::RIGHT_HAND_Z_UP())?;
        Ok(recorder)
    }

    /// Opens a recording written to `path` (see [`RecordSink::Save`]).
    pub fn save(path: impl Into<PathBuf>) -> Result<Self, RecordError> {
        Self::from_config(&RecordConfig::from_sink(RecordSink::Save(path.into())))
    }

    /// Opens a recording streamed to a viewer at `url` (default URL if `None`).
    pub fn connect(url: Option<&str>) -> Result<Self, RecordError> {
        Self::from_config(&RecordConfig::from_sink(RecordSink::Connect(
            url.map(str::to_owned),
        )))
    }

    /// Spawns a viewer and opens a recording streamed to it.
    pub fn spawn() -> Result<Self, RecordError> {
        Self::from_config(&RecordConfig::from_sink(RecordSink::Spawn))
    }

    /// Opens an in-memory recording (for tests).
    pub fn memory() -> Result<Self, RecordError> {
        Self::from_config(&RecordConfig::from_sink(RecordSink::Memory))
    }

    /// The underlying stream, for logging anything the helpers do not cover.
    pub fn stream(&self) -> &RecordingStream {
        &self.stream
    }

    /// The output file for [`RecordSink::Save`] (it exists only after [`Recorder::finish`]).
    pub fn output_path(&self) -> Option<&Path> {
        match &self.output {
            Output::File { path, .. } => Some(path),
            _ => None,
        }
    }

    /// The in-progress file for [`RecordSink::Save`].
    pub fn partial_path(&self) -> Option<&Path> {
        match &self.output {
            Output::File { partial, .. } => Some(partial),
            _ => None,
        }
    }

    /// Gives the controllers their colours in this order (the order of the
    /// comparison), before anything is logged; a controller first seen later
    /// gets the next free colour.
    pub fn register_controllers<S: AsRef<str>>(&self, names: &[S]) -> Result<(), RecordError> {
        let mut map = self.controllers();
        for name in names {
            check_controller(name.as_ref())?;
            state_of(&mut map, name.as_ref());
        }
        Ok(())
    }

    /// Names the control inputs in the series names (`u vx` instead of `u 0`);
    /// call before the first step.
    pub fn set_input_names<S: AsRef<str>>(&self, names: &[S]) {
        *self
            .input_names
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner) =
            names.iter().map(|n| n.as_ref().to_owned()).collect();
    }

    fn input_names(&self) -> Vec<String> {
        self.input_names
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .clone()
    }

    /// Name and RGB of `controller`'s colour (registering it if new).
    pub fn colour_of(&self, controller: &str) -> (&'static str, [u8; 3]) {
        controller_colour(state_of(&mut self.controllers(), controller).colour)
    }

    /// Sends a blueprint (the default one of [`crate::blueprint::ViewLayout`],
    /// or a user's file) and makes it the active and default layout of this
    /// recording's application.
    pub fn send_blueprint(&self, blueprint: BlueprintMessages) {
        let (msgs, activation) = blueprint.for_application(&self.application_id);
        self.stream.send_blueprint(msgs, activation);
    }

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

    fn controllers(&self) -> MutexGuard<'_, HashMap<String, ControllerState>> {
        // A panic in another logging thread leaves plain bookkeeping behind,
        // which is still usable.
        self.controllers
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    fn log<A: rerun::AsComponents + ?Sized>(
        &self,
        entity: &EntityPath,
        archetype: &A,
    ) -> Result<(), RecordError> {
        self.stream
            .log(entity.clone(), archetype)
            .map_err(|e| RecordError::Log {
                entity: entity.to_string(),
                source: Box::new(e),
            })
    }

    fn log_static<A: rerun::AsComponents + ?Sized>(
        &self,
        entity: &EntityPath,
        archetype: &A,
    ) -> Result<(), RecordError> {
        self.stream
            .log_static(entity.clone(), archetype)
            .map_err(|e| RecordError::Log {
                entity: entity.to_string(),
                source: Box::new(e),
            })
    }

    fn log_shape(&self, entity: &EntityPath, shape: ShapeArchetype) -> Result<(), RecordError> {
        match shape {
            ShapeArchetype::Boxes(a) => self.log_static(entity, &a),
            ShapeArchetype::Ellipsoids(a) => self.log_static(entity, &a),
            ShapeArchetype::Capsules(a) => self.log_static(entity, &a),
            ShapeArchetype::Cylinders(a) => self.log_static(entity, &a),
        }
    }

    /// Sets this thread's `step` and `sim_time` timelines. [`Recorder::log_step`]
    /// calls it; call it yourself before events logged outside a step.
    pub fn set_time(&self, step: i64, time_secs: f64) {
        self.stream.set_time_sequence(paths::TIMELINE_STEP, step);
        self.stream
            .set_duration_secs(paths::TIMELINE_SIM_TIME, time_secs);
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
        for obstacle in &scene.obstacles {
            let shape = convert::shape_archetype(
                &obstacle.visual.shape,
                obstacle.visual.rgba,
                Some(&obstacle.pose),
                Some(&obstacle.visual.name),
            );
            self.log_shape(&paths::obstacle(&obstacle.visual.name), shape)?;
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
            let point = Points3D::new([convert::vec3(goal.position)])
                .with_radii([goal.radius_m as f32])
                .with_colors([rgb(GOAL_RGB)])
                .with_labels(["goal"]);
            self.log_static(&paths::goal(), &point)?;
        }
        if !scene.reference.is_empty() {
            let strip: Vec<[f32; 3]> = scene.reference.iter().copied().map(convert::vec3).collect();
            let line = LineStrips3D::new([strip])
                .with_colors([rerun::Color::from_unmultiplied_rgba(200, 200, 200, 160)])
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
                (colour, SERIES_WIDTH)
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
    /// robot geoms, extends the trajectory, and logs every plot series. A QP
    /// status different from the previous step's is logged as a debug event.
    pub fn log_step(&self, controller: &str, step: &StepRecord) -> Result<(), RecordError> {
        check_controller(controller)?;
        self.set_time(step.step, step.time_secs);
        let mut controllers = self.controllers();
        let state = state_of(&mut controllers, controller);
        let (_, colour) = controller_colour(state.colour);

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
        )?;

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
        }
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

    /// The recording so far as `.rrd` bytes, for [`RecordSink::Memory`]
    /// (drains it; `None` for other sinks).
    pub fn memory_rrd_bytes(&self) -> Result<Option<Vec<u8>>, RecordError> {
        match &self.output {
            Output::Memory(storage) => {
                storage
                    .drain_as_bytes()
                    .map(Some)
                    .map_err(|e| RecordError::Encode {
                        message: e.to_string(),
                    })
            }
            _ => Ok(None),
        }
    }

    /// Ends the recording without completing it. A saved recording is closed and
    /// kept as [`incomplete_path`] (`<stem>.incomplete.rrd`), which it returns, so
    /// it never looks finished yet can still be inspected; `None` for other sinks
    /// or when the rename fails (the data then stays at its `.partial-<pid>`).
    pub fn abandon(self) -> Option<PathBuf> {
        let delivered = match &self.output {
            Output::Live => self.stream.flush_with_timeout(LIVE_FLUSH_TIMEOUT).is_ok(),
            Output::File { .. } | Output::Memory(_) => true,
        };
        let kept = match &self.output {
            Output::File { path, partial } => {
                let _ = self.stream.flush_blocking();
                self.stream.finalize_deferred_sinks();
                let to = incomplete_path(path);
                std::fs::rename(partial, &to).ok().map(|()| to)
            }
            _ => None,
        };
        self.release(delivered);
        kept
    }

    /// Drops the stream, except a live one that could not deliver: dropping a
    /// stream whose gRPC sink is stuck blocks forever in the SDK's forwarding
    /// thread, so that stream is left to the end of the process (a bounded leak).
    fn release(self, delivered: bool) {
        match self.output {
            Output::Live if !delivered => std::mem::forget(self.stream),
            _ => drop(self.stream),
        }
    }

    /// Flushes everything to the sink and, for [`RecordSink::Save`], completes
    /// the file and renames it to the output path, which it returns.
    pub fn finish(self) -> Result<Option<PathBuf>, RecordError> {
        let flushed = match &self.output {
            // A viewer that died (say, no display) can leave a gRPC flush waiting
            // forever: bound it, so the run ends with an error instead of hanging.
            Output::Live => self.stream.flush_with_timeout(LIVE_FLUSH_TIMEOUT),
            Output::File { .. } | Output::Memory(_) => self.stream.flush_blocking(),
        };
        if let Err(source) = flushed {
            self.release(false);
            return Err(RecordError::Flush { source });
        }
        match &self.output {
            Output::File { path, partial } => {
                // Drops the file sink, which writes the footer and closes the file.
                self.stream.finalize_deferred_sinks();
                std::fs::rename(partial, path).map_err(|source| RecordError::Finalize {
                    partial: partial.clone(),
                    path: path.clone(),
                    source,
                })?;
                Ok(Some(path.clone()))
            }
            Output::Memory(_) | Output::Live => Ok(None),
        }
    }
}
