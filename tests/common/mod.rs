//! Helpers of the top-level tests (`mod common;`): the workspace's test kit
//! (`drcbf-testkit`, which every crate's tests use) under the names these files use;
//! not every test uses every helper.
#![allow(dead_code)]

use std::path::PathBuf;

/// The path of a shipped MJCF model (`models/<name>`).
pub fn model_path(name: &str) -> String {
    drcbf_testkit::model_path(name)
}

/// A fresh, empty folder `<name>` under Cargo's scratch space for these tests.
pub fn scratch(name: &str) -> PathBuf {
    drcbf_testkit::scratch!(name)
}
