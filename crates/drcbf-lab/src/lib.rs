//! drcbf's application services, shared by its two front ends (the `drcbf`
//! command line and the Python package): loading the scenario a user names
//! ([`front`]), running its episodes and recording them to Rerun
//! ([`recording`]), the parallel batch runner ([`runner`]), batch reports and
//! figures ([`report`]), the calibration of ε for a scenario ([`calibrate`]) and
//! the falsifier's search ([`falsify`]).
//!
//! It sits above the simulator (`drcbf-sim`) and the recorder (`drcbf-record`),
//! and is where the two meet: the recorder takes plain data, and
//! [`recording::RunRecorder`] extracts it from MuJoCo. Errors are typed
//! ([`LabError`], each naming the bad value); nothing here parses arguments
//! or prints, except what a caller hands in ([`runner::Progress`], the
//! falsifier's log lines).

pub mod calibrate;
pub mod error;
pub mod falsify;
pub mod front;
pub mod recording;
pub mod report;
pub mod runner;

pub use error::{chain_text, one_line, printable, LabError};
