//! Reading and appending results files: torn tails, unreadable lines, one locked writer.

use super::*;

/// What reading a results file found.
#[derive(Debug, Default)]
pub struct ReadOutcome {
    /// The records, in file order.
    pub records: Vec<EpisodeRecord>,
    /// 1-based numbers of complete lines that are not records.
    pub unreadable: Vec<usize>,
    /// Bytes of an unterminated last line that is not a record (a write cut
    /// short by a kill): ignored, its episode counts as not done.
    pub torn_tail: usize,
    /// Bytes up to the end of the last record or complete line: what remains
    /// once the torn tail is cut off.
    pub valid_len: u64,
}

/// Parses the bytes of a results file, line by line. Bytes, not text: a torn
/// tail may end inside a multi-byte character.
pub fn parse_results(bytes: &[u8]) -> ReadOutcome {
    let mut out = ReadOutcome::default();
    let mut start = 0;
    let mut lineno = 0;
    while start < bytes.len() {
        lineno += 1;
        let (end, next) = match bytes[start..].iter().position(|&b| b == b'\n') {
            Some(i) => (start + i, start + i + 1),
            None => (bytes.len(), bytes.len()),
        };
        let terminated = next > end;
        let line = bytes[start..end].trim_ascii();
        if !line.is_empty() {
            match serde_json::from_slice::<EpisodeRecord>(line) {
                Ok(r) => out.records.push(r),
                // Only the start of a record is a torn write; an unterminated line of
                // another file (a text whose last line has no newline) is no record
                // and is kept (it was cut off as a "torn tail").
                Err(_) if !terminated && record_start(line) => {
                    out.torn_tail = end - start;
                    break;
                }
                Err(_) => out.unreadable.push(lineno),
            }
        }
        start = next;
        out.valid_len = start as u64;
    }
    out
}

/// Whether `line` begins as a record does, `{"key":` (or is a prefix of that).
fn record_start(line: &[u8]) -> bool {
    const START: &[u8] = b"{\"key\":";
    line.starts_with(START) || START.starts_with(line)
}

/// Reads and parses a results file (a missing file is an error).
pub fn read_results(path: &Path) -> Result<ReadOutcome, BatchError> {
    let bytes =
        crate::inputs::read_capped(path, crate::inputs::MAX_RESULTS_BYTES).map_err(io_err(path))?;
    let read = parse_results(&bytes);
    // A record of a format this build does not know would be read by the rules
    // of an older one (`identity.format = 9` used to be counted).
    if let Some((i, r)) = read
        .records
        .iter()
        .enumerate()
        .find(|(_, r)| r.identity.format > RECORD_FORMAT)
    {
        return Err(BatchError::NewerFormat {
            path: path.display().to_string(),
            key: r.key.chars().take(200).collect(),
            record: i + 1,
            format: r.identity.format,
        });
    }
    Ok(read)
}

/// The records of a results file: a missing file has none, a torn last line is
/// ignored, any other line that is not a record is an error naming it.
pub fn read_records(path: &Path) -> Result<Vec<EpisodeRecord>, BatchError> {
    let r = match read_results(path) {
        Ok(r) => r,
        Err(BatchError::Io { source, .. }) if source.kind() == std::io::ErrorKind::NotFound => {
            return Ok(vec![])
        }
        Err(e) => return Err(e),
    };
    if !r.unreadable.is_empty() {
        return Err(BatchError::Unreadable {
            path: path.display().to_string(),
            lines: r.unreadable,
        });
    }
    Ok(r.records)
}

/// The last record of each key, in file order, and how many earlier ones it
/// superseded (a resume after an edit appends a new record beside the old one).
pub fn latest_by_key(records: Vec<EpisodeRecord>) -> (Vec<EpisodeRecord>, usize) {
    let mut last: std::collections::HashMap<String, usize> = std::collections::HashMap::new();
    for (i, r) in records.iter().enumerate() {
        last.insert(r.key.clone(), i);
    }
    let n = records.len();
    let kept: Vec<EpisodeRecord> = records
        .into_iter()
        .enumerate()
        .filter(|(i, r)| last.get(&r.key) == Some(i))
        .map(|(_, r)| r)
        .collect();
    let superseded = n - kept.len();
    (kept, superseded)
}

/// The process holding a `flock` on `file`, from the kernel's lock table.
pub(super) fn lock_holder(file: &std::fs::File) -> Option<u32> {
    use std::os::unix::fs::MetadataExt;
    let ino = file.metadata().ok()?.ino();
    let table = std::fs::read_to_string("/proc/locks").ok()?;
    table.lines().find_map(|l| {
        // "1: FLOCK  ADVISORY  WRITE 1234 08:01:5678 0 EOF"
        let f: Vec<&str> = l.split_whitespace().collect();
        let inode = f.get(5)?.rsplit(':').next()?.parse::<u64>().ok()?;
        (f.get(1) == Some(&"FLOCK") && inode == ino)
            .then(|| f.get(4)?.parse().ok())
            .flatten()
    })
}

/// Takes the exclusive lock of a results file, or names who holds it.
pub(super) fn lock_exclusive(file: &std::fs::File, path: &Path) -> Result<(), BatchError> {
    match file.try_lock() {
        Ok(()) => Ok(()),
        Err(std::fs::TryLockError::WouldBlock) => Err(BatchError::Locked {
            path: path.display().to_string(),
            holder: lock_holder(file),
        }),
        Err(std::fs::TryLockError::Error(e)) => Err(io_err(path)(e)),
    }
}

/// Appends lines to the results file, one flushed write per record. The file is
/// locked exclusively while the writer lives (the lock ends with the process, so
/// a killed batch leaves none behind).
pub struct ResultsWriter {
    path: PathBuf,
    file: std::fs::File,
}

impl ResultsWriter {
    /// Opens `path` for appending (a symbolic link is followed; a device, FIFO or
    /// folder is refused), takes its lock, reads what it holds, and cuts off a
    /// torn last line so that the next record starts on a line of its own.
    pub fn open(path: &Path) -> Result<(Self, ReadOutcome), BatchError> {
        use std::io::Read;
        let target = crate::fsio::resolve_output(path)?;
        if let Some(p) = target.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(p).map_err(io_err(p))?;
        }
        let mut file = std::fs::OpenOptions::new()
            .read(true)
            .append(true)
            .create(true)
            .open(&target)
            .map_err(io_err(path))?;
        lock_exclusive(&file, path)?;
        let mut bytes = Vec::new();
        file.read_to_end(&mut bytes).map_err(io_err(path))?;
        let read = parse_results(&bytes);
        if read.records.is_empty() && !read.unreadable.is_empty() {
            return Err(BatchError::NotResults {
                path: path.display().to_string(),
                lines: read.unreadable.len(),
            });
        }
        let valid = read.valid_len as usize;
        if valid < bytes.len() {
            file.set_len(read.valid_len).map_err(io_err(path))?;
        }
        if valid > 0 && bytes[valid - 1] != b'\n' {
            file.write_all(b"\n").map_err(io_err(path))?;
        }
        Ok((
            Self {
                path: path.to_path_buf(),
                file,
            },
            read,
        ))
    }

    /// Appends one record as one line; first checks that the file is still the
    /// one at the path (a results file moved or deleted mid-run took every later
    /// record with it).
    pub fn append(&mut self, r: &EpisodeRecord) -> Result<(), BatchError> {
        use std::os::unix::fs::MetadataExt;
        let open = self.file.metadata().map_err(io_err(&self.path))?;
        let here = crate::fsio::resolve_output(&self.path)
            .ok()
            .and_then(|t| std::fs::metadata(t).ok());
        if open.nlink() == 0 || here.is_none_or(|m| (m.dev(), m.ino()) != (open.dev(), open.ino()))
        {
            return Err(BatchError::Vanished {
                path: self.path.display().to_string(),
            });
        }
        let mut line = serde_json::to_string(r).map_err(|e| BatchError::Io {
            path: self.path.display().to_string(),
            source: std::io::Error::other(e),
        })?;
        line.push('\n');
        self.file
            .write_all(line.as_bytes())
            .map_err(io_err(&self.path))?;
        self.file.flush().map_err(io_err(&self.path))
    }
}
