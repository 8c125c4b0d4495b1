//! Output files that are complete or absent, and that replace nothing but a file.
//!
//! Every result file drcbf writes (summaries, step logs, batch results, reports,
//! recordings) goes through [`AtomicFile`]: the bytes go to a hidden temporary file
//! beside the target and are renamed onto it only when complete, so a crash, a full
//! disk or a kill leaves the previous file (or nothing), never a truncated one. The
//! target is resolved first:
//! - a symbolic link is written *through*: its target is replaced, the link stays;
//! - a directory, a device (`/dev/null`, `/dev/full`), a FIFO or a socket is refused
//!   ([`OutputError::NotAFile`]), because a rename would replace the special file
//!   with a regular one (as root, `/dev/null` would stop being a device).
//!
//! The temporary file is removed when an [`AtomicFile`] is dropped uncommitted, and
//! temporaries of earlier processes that no longer run (killed with `-9`) are removed
//! the next time the same target is written.

use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};

/// Why an output could not be written.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// The path names something other than a regular file.
    #[error("{} is {what}, not a regular file: refusing to replace it", path.display())]
    NotAFile {
        /// The path given.
        path: PathBuf,
        /// What it is ("a directory", "a character device", …).
        what: &'static str,
    },
    /// Two outputs of one command name the same file.
    #[error("{} is given as both {first} and {second}", path.display())]
    SameFile {
        /// The shared path.
        path: PathBuf,
        /// The first option naming it.
        first: String,
        /// The second option naming it.
        second: String,
    },
    /// An I/O error on the named path.
    #[error("cannot write {}: {source}", path.display())]
    Io {
        /// The file being written (the target or its temporary).
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> OutputError + '_ {
    move |source| OutputError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// What a file that is not a regular file is ("a directory", "a FIFO", …).
pub(crate) fn describe(ft: &std::fs::FileType) -> &'static str {
    use std::os::unix::fs::FileTypeExt;
    if ft.is_dir() {
        "a directory"
    } else if ft.is_char_device() {
        "a character device"
    } else if ft.is_block_device() {
        "a block device"
    } else if ft.is_fifo() {
        "a FIFO"
    } else if ft.is_socket() {
        "a socket"
    } else {
        "not a regular file"
    }
}

/// The file a write to `path` must replace: `path` itself, or the final target of
/// a chain of symbolic links (a dangling link resolves to the file it names).
/// Errors when that target exists and is not a regular file.
pub fn resolve_output(path: &Path) -> Result<PathBuf, OutputError> {
    let mut p = path.to_path_buf();
    // A bounded walk: a link cycle ends in an error rather than a loop.
    for _ in 0..40 {
        match std::fs::symlink_metadata(&p) {
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(p),
            Err(e) => return Err(io_err(path)(e)),
            Ok(m) if m.file_type().is_symlink() => {
                let link = std::fs::read_link(&p).map_err(io_err(&p))?;
                p = match p.parent() {
                    Some(dir) if link.is_relative() => dir.join(link),
                    _ => link,
                };
            }
            Ok(m) if m.file_type().is_file() => return Ok(p),
            Ok(m) => {
                return Err(OutputError::NotAFile {
                    path: path.to_path_buf(),
                    what: describe(&m.file_type()),
                })
            }
        }
    }
    Err(io_err(path)(std::io::Error::other(
        "too many levels of symbolic links",
    )))
}

/// Refuses two outputs of one command that resolve to the same file.
pub fn check_distinct(outputs: &[(&str, &Path)]) -> Result<(), OutputError> {
    let mut seen: Vec<(&str, PathBuf)> = Vec::new();
    for (name, p) in outputs {
        let r = resolve_output(p)?;
        let key = canonical_or_self(&r);
        if let Some((first, _)) = seen.iter().find(|(_, k)| *k == key) {
            return Err(OutputError::SameFile {
                path: p.to_path_buf(),
                first: (*first).to_owned(),
                second: (*name).to_owned(),
            });
        }
        seen.push((name, key));
    }
    Ok(())
}

/// The absolute form of a path whose parent exists (the file itself may not).
pub fn canonical_or_self(p: &Path) -> PathBuf {
    if let Ok(c) = std::fs::canonicalize(p) {
        return c;
    }
    match (p.parent(), p.file_name()) {
        (Some(dir), Some(name)) => {
            let dir = if dir.as_os_str().is_empty() {
                Path::new(".")
            } else {
                dir
            };
            std::fs::canonicalize(dir)
                .map(|d| d.join(name))
                .unwrap_or_else(|_| p.to_path_buf())
        }
        _ => p.to_path_buf(),
    }
}

fn temp_prefix(target: &Path) -> Option<(PathBuf, String)> {
    let name = target.file_name()?.to_string_lossy().into_owned();
    let dir = match target.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    Some((dir, format!(".{name}.partial-")))
}

/// Removes temporaries of `target` left by processes that no longer run.
fn sweep_stale(target: &Path) {
    let Some((dir, prefix)) = temp_prefix(target) else {
        return;
    };
    let Ok(entries) = std::fs::read_dir(&dir) else {
        return;
    };
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        let Some(rest) = name.strip_prefix(&prefix) else {
            continue;
        };
        let pid = rest
            .split(['-', '.'])
            .next()
            .and_then(|s| s.parse::<u32>().ok());
        if let Some(pid) = pid {
            if pid != std::process::id() && !Path::new(&format!("/proc/{pid}")).exists() {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }
}

/// A file being written; it appears at its target only on [`AtomicFile::commit`].
#[derive(Debug)]
pub struct AtomicFile {
    target: PathBuf,
    temp: PathBuf,
    file: Option<File>,
}

impl AtomicFile {
    /// Starts writing `path`: resolves it (links through, special files refused),
    /// creates its folder if needed, and opens a fresh hidden temporary beside it.
    pub fn create(path: &Path) -> Result<Self, OutputError> {
        use std::sync::atomic::{AtomicU64, Ordering};
        static COUNTER: AtomicU64 = AtomicU64::new(0);
        let target = resolve_output(path)?;
        let (dir, prefix) = temp_prefix(&target).ok_or_else(|| OutputError::NotAFile {
            path: path.to_path_buf(),
            what: "a path without a file name",
        })?;
        std::fs::create_dir_all(&dir).map_err(io_err(&dir))?;
        sweep_stale(&target);
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        // The target's extension is kept: writers such as image encoders choose
        // the format from it.
        let ext = target
            .extension()
            .map(|e| format!(".{}", e.to_string_lossy()))
            .unwrap_or_default();
        let temp = dir.join(format!("{prefix}{}-{n}{ext}", std::process::id()));
        let file = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&temp)
            .map_err(io_err(path))?;
        Ok(Self {
            target,
            temp,
            file: Some(file),
        })
    }

    /// The file that [`commit`](Self::commit) replaces.
    pub fn target(&self) -> &Path {
        &self.target
    }

    /// The temporary being written.
    pub fn temp_path(&self) -> &Path {
        &self.temp
    }

    /// Flushes to disk and renames the temporary onto the target.
    pub fn commit(mut self) -> Result<PathBuf, OutputError> {
        if let Some(f) = self.file.take() {
            f.sync_all().map_err(io_err(&self.temp))?;
        }
        std::fs::rename(&self.temp, &self.target).map_err(io_err(&self.target))?;
        Ok(std::mem::take(&mut self.target))
    }

    /// Renames an already-written temporary (written by another library that
    /// needed the path, e.g. a recording sink) onto the target.
    pub fn commit_external(mut self) -> Result<PathBuf, OutputError> {
        self.file = None;
        std::fs::rename(&self.temp, &self.target).map_err(io_err(&self.target))?;
        Ok(std::mem::take(&mut self.target))
    }
}

impl Write for AtomicFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        match self.file.as_mut() {
            Some(f) => f.write(buf),
            None => Err(std::io::Error::other("file already committed")),
        }
    }
    fn flush(&mut self) -> std::io::Result<()> {
        match self.file.as_mut() {
            Some(f) => f.flush(),
            None => Ok(()),
        }
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        // Uncommitted (an error or a panic on the way): leave no temporary behind.
        if !self.target.as_os_str().is_empty() {
            self.file = None;
            let _ = std::fs::remove_file(&self.temp);
        }
    }
}

/// Writes `bytes` to `path` atomically (see the module documentation).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<PathBuf, OutputError> {
    let mut f = AtomicFile::create(path)?;
    f.write_all(bytes).map_err(io_err(path))?;
    f.commit()
}

/// Checks before any work that `path` can be written: resolves it, creates its
/// folder and opens (then removes) a temporary beside it.
pub fn probe_output(path: &Path) -> Result<(), OutputError> {
    AtomicFile::create(path).map(drop)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmpdir(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("drcbf-fsio-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).expect("tmp dir");
        d
    }

    fn names(d: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(d)
            .expect("read dir")
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn devices_and_folders_are_refused() {
        for p in ["/dev/null", "/dev/full"] {
            let e = write_atomic(Path::new(p), b"x").expect_err(p);
            assert!(e.to_string().contains("character device"), "{p}: {e}");
        }
        let d = tmpdir("dir");
        let e = write_atomic(&d, b"x").expect_err("dir");
        assert!(e.to_string().contains("a directory"), "{e}");
    }

    #[test]
    fn a_symlink_is_written_through_and_stays_a_link() {
        let d = tmpdir("link");
        let real = d.join("real.json");
        std::fs::write(&real, "old").expect("write");
        let link = d.join("link.json");
        std::os::unix::fs::symlink("real.json", &link).expect("symlink");
        write_atomic(&link, b"new").expect("write through");
        assert!(std::fs::symlink_metadata(&link)
            .expect("meta")
            .file_type()
            .is_symlink());
        assert_eq!(std::fs::read_to_string(&real).expect("read"), "new");
        assert_eq!(names(&d), ["link.json", "real.json"]);
        // A link to a device is refused like the device.
        let dev = d.join("dev");
        std::os::unix::fs::symlink("/dev/null", &dev).expect("symlink");
        assert!(write_atomic(&dev, b"x").is_err());
    }

    #[test]
    fn an_uncommitted_file_leaves_nothing_and_stale_temporaries_are_swept() {
        let d = tmpdir("drop");
        let t = d.join("out.json");
        {
            let mut f = AtomicFile::create(&t).expect("create");
            f.write_all(b"half").expect("write");
            assert!(f.temp_path().to_string_lossy().ends_with(".json"));
        }
        assert!(names(&d).is_empty(), "{:?}", names(&d));
        // A temporary of a process that no longer runs (pid 0 is never a process
        // of ours; /proc/0 does not exist).
        std::fs::write(d.join(".out.json.partial-0-0.json"), "stale").expect("write");
        write_atomic(&t, b"done").expect("write");
        assert_eq!(names(&d), ["out.json"]);
    }

    #[test]
    fn the_same_file_twice_is_refused() {
        let d = tmpdir("same");
        let a = d.join("x.json");
        let e = check_distinct(&[("--summary", &a), ("--save", &d.join(".").join("x.json"))])
            .expect_err("same");
        assert!(e.to_string().contains("--summary"), "{e}");
        check_distinct(&[("--summary", &a), ("--save", &d.join("y.rrd"))]).expect("distinct");
    }
}
