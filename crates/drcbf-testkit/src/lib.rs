//! What the tests of every drcbf crate share, as a dev-dependency: a fresh scratch
//! folder ([`scratch!`]), the path of a shipped MJCF model ([`model_path`]) and a
//! counting allocator for the allocation tests ([`alloc`]).

pub mod alloc;

use std::path::{Path, PathBuf};

/// A fresh, empty folder `name` under `tmp` (kept after the run, so the files can
/// be inspected). Tests call it through [`scratch!`], which passes their crate's
/// own scratch space.
pub fn scratch_in(tmp: &str, name: &str) -> PathBuf {
    let dir = Path::new(tmp).join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("create scratch folder");
    dir
}

/// A fresh, empty folder `name` under the calling test crate's scratch space
/// (Cargo's `CARGO_TARGET_TMPDIR`, read where the macro is used).
#[macro_export]
macro_rules! scratch {
    ($name:expr) => {
        $crate::scratch_in(env!("CARGO_TARGET_TMPDIR"), $name)
    };
}

/// The path of a shipped MJCF model (`models/<name>`, which lives in the core crate
/// that embeds it).
pub fn model_path(name: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../drcbf-core/models")
        .join(name)
        .display()
        .to_string()
}
