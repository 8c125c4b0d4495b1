//! Input files read with a bound: a regular file (after symbolic links) of at most
//! a stated size, so `--config /dev/zero`, a FIFO or a runaway file is refused
//! naming it before any of it is held in memory (it grew to the OOM killer).

use std::io::Read;
use std::path::Path;

/// The largest scenario or batch file (TOML) drcbf reads.
pub const MAX_TEXT_INPUT_BYTES: u64 = 16 << 20;

/// The largest MJCF file drcbf reads (also MuJoCo's bound in `drcbf-sim`).
pub const MAX_MODEL_BYTES: u64 = 64 << 20;

/// The largest results file (`episodes.jsonl`) drcbf reads whole.
pub const MAX_RESULTS_BYTES: u64 = 16 << 30;

fn refused(what: String) -> std::io::Error {
    std::io::Error::new(std::io::ErrorKind::InvalidInput, what)
}

/// The bytes of the regular file at `path`, at most `max` of them. Errors (as
/// [`std::io::Error`], for the caller to name the file): not a regular file
/// (a directory, a device, a FIFO, a socket), larger than `max`, or unreadable. A
/// file that grows while it is read is cut at `max + 1` bytes and refused.
pub fn read_capped(path: &Path, max: u64) -> std::io::Result<Vec<u8>> {
    let meta = std::fs::metadata(path)?;
    let ft = meta.file_type();
    if !ft.is_file() {
        let what = crate::fsio::describe(&ft);
        return Err(refused(format!("it is {what}, not a regular file")));
    }
    let too_big = |n: u64| {
        refused(format!(
            "it holds {n} bytes or more, past the limit of {max}"
        ))
    };
    if meta.len() > max {
        return Err(too_big(meta.len()));
    }
    let mut bytes = Vec::with_capacity(meta.len() as usize);
    std::fs::File::open(path)?
        .take(max + 1)
        .read_to_end(&mut bytes)?;
    if bytes.len() as u64 > max {
        return Err(too_big(max + 1));
    }
    Ok(bytes)
}

/// [`read_capped`] as UTF-8 text (invalid UTF-8 is an `InvalidData` error).
pub fn read_capped_text(path: &Path, max: u64) -> std::io::Result<String> {
    String::from_utf8(read_capped(path, max)?).map_err(|e| {
        std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!(
                "it is not UTF-8 text (byte {})",
                e.utf8_error().valid_up_to()
            ),
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn devices_folders_and_big_files_are_refused_and_files_read() {
        let e = read_capped(Path::new("/dev/zero"), 10).unwrap_err();
        assert!(e.to_string().contains("a character device"), "{e}");
        let e = read_capped(Path::new("/tmp"), 10).unwrap_err();
        assert!(e.to_string().contains("a directory"), "{e}");
        let dir = std::env::temp_dir().join(format!("drcbf-inputs-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = dir.join("a.toml");
        std::fs::write(&f, "0123456789").unwrap();
        assert_eq!(read_capped(&f, 10).unwrap(), b"0123456789");
        let e = read_capped(&f, 9).unwrap_err();
        assert!(e.to_string().contains("past the limit of 9"), "{e}");
        std::fs::write(&f, [0xff, 0xfe]).unwrap();
        let e = read_capped_text(&f, 9).unwrap_err();
        assert!(e.to_string().contains("not UTF-8"), "{e}");
        let link = dir.join("zero.toml");
        let _ = std::fs::remove_file(&link);
        std::os::unix::fs::symlink("/dev/zero", &link).unwrap();
        let e = read_capped(&link, 10).unwrap_err();
        assert!(e.to_string().contains("a character device"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
