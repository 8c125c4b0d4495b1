//! Helpers shared by the test files of every crate of the workspace. A crate's test
//! includes this file with `#[path = "../../../tests/common/mod.rs"] mod common;`
//! (the top-level tests with `mod common;`); not every test uses every helper.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

/// A fresh, empty folder `<name>` under Cargo's per-crate scratch space (kept after
/// the run, so the files can be inspected).
pub fn scratch(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("create scratch folder");
    dir
}

/// The path of a shipped MJCF model (`models/<name>`, which lives in the core crate
/// that embeds it).
pub fn model_path(name: &str) -> String {
    let manifest = Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = [
        manifest.join("models"),
        manifest.join("../drcbf-core/models"),
    ]
    .into_iter()
    .find(|d| d.is_dir())
    .expect("the models folder");
    dir.join(name).display().to_string()
}
