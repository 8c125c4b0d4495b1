//! Errors of the recorder.

use std::path::PathBuf;

/// What can go wrong while setting up, writing or finishing a recording.
///
/// Rerun's own errors are boxed: they are large, and these paths are cold.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// The output path cannot hold a recording (no file name, missing folder, a
    /// folder in the way).
    #[error("cannot write recording to {}: {reason}", path.display())]
    OutputPath {
        /// The requested output path.
        path: PathBuf,
        /// Why it cannot be used.
        reason: &'static str,
    },
    /// The output is not a regular file (a device, FIFO or folder) or its link
    /// cannot be resolved.
    #[error(transparent)]
    Output(#[from] drcbf_core::fsio::OutputError),
    /// The in-progress file beside the output could not be created.
    #[error("cannot write recording to {} (creating {}): {source}", path.display(), partial.display())]
    Unwritable {
        /// The requested output path.
        path: PathBuf,
        /// The temporary file that could not be created.
        partial: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A recording to read cannot be read (missing, unreadable): the I/O error kept,
    /// so callers can tell a missing file from a malformed one.
    #[error("cannot read recording {}: {source}", path.display())]
    Unreadable {
        /// The recording's path.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The application id is not one Rerun accepts.
    #[error("invalid Rerun application id {id:?}: {message}")]
    ApplicationId {
        /// The offending id.
        id: String,
        /// Rerun's reason.
        message: String,
    },
    /// Rerun refused to open the recording stream.
    #[error("cannot open the Rerun recording stream ({sink}): {source}")]
    Stream {
        /// Which sink was being opened, with its path or URL.
        sink: String,
        /// Rerun's error.
        source: Box<crate::rerun::RecordingStreamError>,
    },
    /// The viewer could not be spawned (usually: `rerun` is not on `PATH`).
    #[error(
        "cannot spawn the Rerun viewer (install it with `pip install rerun-sdk==0.36.3`, or use --save): {source}"
    )]
    Spawn {
        /// Rerun's error.
        source: Box<crate::rerun::RecordingStreamError>,
    },
    /// Logging to an entity failed (serialisation).
    #[error("cannot log {entity}: {source}")]
    Log {
        /// The entity path.
        entity: String,
        /// Rerun's error.
        source: Box<crate::rerun::RecordingStreamError>,
    },
    /// Flushing the recording to its sink failed.
    #[error("cannot flush the recording: {source}")]
    Flush {
        /// Rerun's error.
        source: crate::rerun::sink::SinkFlushError,
    },
    /// Encoding the in-memory recording failed.
    #[error("cannot encode the in-memory recording: {message}")]
    Encode {
        /// Rerun's error message.
        message: String,
    },
    /// Writing the recording's file failed (a full disk, a file-size limit); the
    /// in-progress file has been removed, the output path left as it was.
    #[error("cannot write the recording {}: {cause}; nothing was written there", path.display())]
    Write {
        /// The requested output path.
        path: PathBuf,
        /// The I/O error when it could be recovered (Rerun's file writer reports
        /// only that it stopped), else Rerun's message.
        cause: String,
    },
    /// The finished in-progress file could not be renamed to the output path.
    #[error("cannot move finished recording {} to {}: {source}", partial.display(), path.display())]
    Finalize {
        /// The in-progress file.
        partial: PathBuf,
        /// The requested output path.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// Building the blueprint failed (Rerun's error).
    #[error("cannot build the viewer blueprint: {message}")]
    Blueprint {
        /// Rerun's error message.
        message: String,
    },
    /// A blueprint file (`--blueprint`) cannot be used.
    #[error("cannot use blueprint {}: {reason}", path.display())]
    BlueprintFile {
        /// The file.
        path: PathBuf,
        /// Why: unreadable, not a Rerun file, or no blueprint in it.
        reason: String,
    },
    /// A controller name that would collide with the scene's entities.
    #[error(
        "controller name {name:?} is reserved (it names a scene entity under world/ or the reference lines under plots/)"
    )]
    ReservedController {
        /// The offending name.
        name: String,
    },
    /// A step carried a different number of robot geom poses than were registered.
    #[error(
        "controller {controller:?}: step has {got} robot geom poses, but {expected} geoms were logged with log_robot_geoms_static"
    )]
    GeomCount {
        /// The controller.
        controller: String,
        /// Geoms registered.
        expected: usize,
        /// Poses in the step.
        got: usize,
    },
}
