//! Output helpers: standard output and error that fail (or stay quiet) instead of
//! panicking when closed, and the checked, atomic writes of output files.

use std::path::Path;

use anyhow::Result;

/// `println!` that returns an error instead of panicking when standard output is
/// closed (`| head -c1`) or full (`> /dev/full`).
macro_rules! outln {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        writeln!(std::io::stdout().lock(), $($t)*)
            .map_err(|e| anyhow::anyhow!("cannot write to standard output: {e}"))?
    }};
}

/// `eprintln!` that ignores a closed standard error instead of panicking (notes
/// and warnings; the exit code still tells the outcome).
macro_rules! ewriteln {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr(), $($t)*);
    }};
}

/// `print!` with the same error handling as [`outln!`].
macro_rules! out {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        write!(std::io::stdout().lock(), $($t)*)
            .map_err(|e| anyhow::anyhow!("cannot write to standard output: {e}"))?
    }};
}

/// Checks before any work that an output can be written (see [`drcbf_core::fsio`]).
pub(crate) fn prepare_output(path: &Path) -> Result<()> {
    Ok(drcbf_core::fsio::probe_output(path)?)
}

/// Writes `bytes` to `path` atomically (see [`drcbf_core::fsio::write_atomic`]).
pub(crate) fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    drcbf_core::fsio::write_atomic(path, bytes)?;
    Ok(())
}
