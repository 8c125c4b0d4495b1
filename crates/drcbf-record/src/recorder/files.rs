//! The files of a saved recording: the in-progress `<file>.partial-<pid>` (checked
//! and created before the episode, stale ones swept) and the `.incomplete.rrd`.

use std::path::{Path, PathBuf};

use crate::error::RecordError;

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
pub(super) fn prepare_output(path: &Path) -> Result<(PathBuf, PathBuf), RecordError> {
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

/// Why writes to `partial` fail, found by appending one byte to it: Rerun's file
/// writer thread stops on an I/O error and reports only "shut down prematurely",
/// so the errno (no space left, file too large) is recovered this way. `None` when
/// the probe succeeds (the cause was something else).
pub(super) fn write_error(partial: &Path) -> Option<String> {
    use std::io::Write;
    let mut f = match std::fs::OpenOptions::new().append(true).open(partial) {
        Ok(f) => f,
        Err(e) => return Some(e.to_string()),
    };
    match f.write_all(b"\0").and_then(|()| f.sync_data()) {
        Ok(()) => None,
        Err(e) => Some(e.to_string()),
    }
}
