//! Rerun recordings of drcbf runs (feature `rerun`).
//!
//! A [`Recorder`] wraps a [`crate::rerun::RecordingStream`] opened for one of the
//! [`RecordSink`]s (`--save file.rrd`, `--connect [url]`, `--spawn`, or memory
//! for tests). The closed loop hands it plain data — [`Scene`], [`GeomVisual`],
//! [`StepRecord`] — and small `log_*` helpers turn that into Rerun archetypes at
//! the entity paths of [`paths`] (the table there is the layout of a recording).
//! This module knows nothing of MuJoCo or of the filter.
//!
//! Each controller gets one colour ([`CONTROLLER_COLOURS`], in the order of
//! [`Recorder::register_controllers`] or of first use) for its robot, trajectory,
//! series and events, and its series are named after it (`cbf · h obstacle_0`).
//! [`Recorder::send_blueprint`] lays the viewer out: the default [`ViewLayout`] of
//! [`blueprint`], or a user's `.rbl` ([`read_blueprint_file`]).
//!
//! ```no_run
//! use drcbf_record::{Recorder, StepRecord, EventLevel};
//! # fn main() -> Result<(), drcbf_record::RecordError> {
//! let rec = Recorder::save("run.rrd")?; // fails here if run.rrd cannot be written
//! for k in 0..10 {
//!     let step = StepRecord { step: k, time_secs: 0.01 * k as f64, ..Default::default() };
//!     rec.log_step("dr-cbf", &step)?;
//! }
//! rec.log_event("dr-cbf", EventLevel::Info, "episode end: goal reached")?;
//! rec.finish()?; // only now does run.rrd appear
//! # Ok(()) }
//! ```
//!
//! Saving writes to `<file>.partial-<pid>` in the same folder and renames it on
//! [`Recorder::finish`], so a half-written recording (a crash, an error that
//! skips `finish`) never looks complete; the partial file is left for
//! inspection.

pub mod blueprint;
mod convert;
mod error;
pub mod paths;
pub mod readback;
mod recorder;
pub mod rerun;
mod types;

pub use blueprint::{read_blueprint_file, BlueprintMessages, Camera, ViewLayout};
pub use error::RecordError;
pub use recorder::{
    controller_colour, incomplete_path, RecordConfig, RecordSink, Recorder, CONTROLLER_COLOURS,
    DEFAULT_APPLICATION_ID, DEFAULT_TRAJECTORY_MAX_POINTS,
};
pub use types::{
    EventLevel, GeomShape, GeomVisual, Goal, NoiseBand, ObstacleStep, PlacedGeom, Pose, Scene,
    StepRecord,
};
