//! Build script: checks that MuJoCo is provisioned (feature `mujoco`) and embeds an
//! rpath to it, so the binary, tests and benches run without LD_LIBRARY_PATH.

use std::path::PathBuf;

fn main() {
    println!("cargo::rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    println!("cargo::rerun-if-changed=build.rs");
    if std::env::var_os("CARGO_FEATURE_MUJOCO").is_none() {
        return;
    }
    let Some(dir) = std::env::var_os("MUJOCO_DYNAMIC_LINK_DIR").map(PathBuf::from) else {
        println!(
            "cargo::error=MUJOCO_DYNAMIC_LINK_DIR is not set: run scripts/fetch-mujoco (or build with --no-default-features)"
        );
        return;
    };
    let lib = dir.join("libmujoco.so");
    if !lib.is_file() {
        println!(
            "cargo::error=MuJoCo 3.17.0 not found at {}: run scripts/fetch-mujoco (or build with --no-default-features)",
            lib.display()
        );
        return;
    }
    println!("cargo::rerun-if-changed={}", lib.display());
    println!("cargo::rustc-link-arg=-Wl,-rpath,{}", dir.display());
}
