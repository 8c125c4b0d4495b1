//! The [`Recorder`]: a Rerun recording stream opened for one of the sinks, its
//! per-controller bookkeeping, and the end of a recording (finished or abandoned).
//! The `log_*` helpers are in `logging`.

mod files;
mod logging;
mod style;

use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};
use std::sync::{Mutex, MutexGuard};
use std::time::Duration;

use crate::rerun::{EntityPath, RecordingStream, RecordingStreamBuilder, ViewCoordinates};

use super::blueprint::BlueprintMessages;
use super::convert::{ShapeArchetype, Trail};
use super::error::RecordError;
use super::paths;

pub use self::files::incomplete_path;
use self::files::prepare_output;
pub use self::style::{controller_colour, CONTROLLER_COLOURS};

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
    /// [`crate::rerun::DEFAULT_CONNECT_URL`] (`rerun+http://127.0.0.1:9876/proxy`).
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
    Memory(crate::rerun::sink::MemorySinkStorage),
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
    /// Each row's state at the last step ([`crate::ObstacleStep::row_state`]).
    row_states: HashMap<String, u8>,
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
    /// Where each obstacle's row mark goes (beside its label), from the scene.
    row_anchors: Mutex<HashMap<String, [f64; 3]>>,
    /// Names of the control inputs, for the series names (`u vx`); index
    /// numbers when not given.
    input_names: Mutex<Vec<String>>,
    application_id: crate::rerun::ApplicationId,
    /// The viewer's URL of a live recording (`--connect`, `--spawn`).
    live: Option<String>,
}

/// A TCP port free on the loopback interface now (the OS picks it).
fn free_port() -> Option<u16> {
    let l = std::net::TcpListener::bind(("127.0.0.1", 0)).ok()?;
    Some(l.local_addr().ok()?.port())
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
        let application_id = crate::rerun::ApplicationId::try_new(config.application_id.clone())
            .map_err(|e| RecordError::ApplicationId {
                id: config.application_id.clone(),
                message: e.to_string(),
            })?;
        // A sink was asked for explicitly (--save, --connect, --spawn), so the
        // `RERUN=off` environment switch must not silently produce an empty file.
        let mut builder = RecordingStreamBuilder::new(application_id.clone()).enabled(true);
        if let Some(id) = &config.recording_id {
            builder = builder.recording_id(id.clone());
        }
        let stream_err = |sink: String| {
            move |e: crate::rerun::RecordingStreamError| RecordError::Stream {
                sink,
                source: Box::new(e),
            }
        };
        let mut live = None;
        let (stream, output) = match &config.sink {
            RecordSink::Save(path) => {
                let (path, partial) = prepare_output(path)?;
                let stream = builder
                    .save(&partial)
                    .map_err(stream_err(format!("file {}", partial.display())))?;
                (stream, Output::File { path, partial })
            }
            RecordSink::Connect(url) => {
                let url = url.as_deref().unwrap_or(crate::rerun::DEFAULT_CONNECT_URL);
                let stream = builder
                    .connect_grpc_opts(url)
                    .map_err(stream_err(format!("connect to {url}")))?;
                live = Some(url.to_owned());
                (stream, Output::Live)
            }
            RecordSink::Spawn => {
                // A port of its own: on Rerun's default 9876 a second run would
                // stream into the first run's viewer.
                let port = free_port().unwrap_or(crate::rerun::DEFAULT_SERVER_PORT);
                let opts = crate::rerun::SpawnOptions {
                    port,
                    ..Default::default()
                };
                let stream = builder.spawn_opts(&opts).map_err(|e| RecordError::Spawn {
                    source: Box::new(e),
                })?;
                live = Some(format!("rerun+http://127.0.0.1:{port}/proxy"));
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
            row_anchors: Mutex::new(HashMap::new()),
            input_names: Mutex::new(Vec::new()),
            application_id,
            live,
        };
        recorder.log_static(&paths::world(), &ViewCoordinates::RIGHT_HAND_Z_UP())?;
        Ok(recorder)
    }

    /// The URL a live recording streams to (`None` for a file or memory): a
    /// spawned viewer listens on a port of its own.
    pub fn live_url(&self) -> Option<&str> {
        self.live.as_deref()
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

    fn controllers(&self) -> MutexGuard<'_, HashMap<String, ControllerState>> {
        // A panic in another logging thread leaves plain bookkeeping behind,
        // which is still usable.
        self.controllers
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    fn log<A: crate::rerun::AsComponents + ?Sized>(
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

    fn log_static<A: crate::rerun::AsComponents + ?Sized>(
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
            ShapeArchetype::Mesh(a) => self.log_static(entity, &a),
        }
    }

    /// Sets this thread's `step` and `sim_time` timelines. [`Recorder::log_step`]
    /// calls it; call it yourself before events logged outside a step.
    pub fn set_time(&self, step: i64, time_secs: f64) {
        self.stream.set_time_sequence(paths::TIMELINE_STEP, step);
        self.stream
            .set_duration_secs(paths::TIMELINE_SIM_TIME, time_secs);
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
            if let Output::File { path, partial } = &self.output {
                let (path, partial) = (path.clone(), partial.clone());
                self.release(false);
                let cause = files::write_error(&partial).unwrap_or_else(|| source.to_string());
                // Nothing half-written is left beside the output.
                let _ = std::fs::remove_file(&partial);
                return Err(RecordError::Write { path, cause });
            }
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
