//! Build script: checks that MuJoCo is provisioned and embeds an rpath to it, so
//! this crate's tests run without LD_LIBRARY_PATH; the library folder is exported
//! (`links = "drcbf_mujoco"`) for the packages above to embed the same rpath.

use std::path::PathBuf;

const FIX: &str =
    "run scripts/fetch-mujoco (or build only the math core: cargo build -p drcbf-core)";

fn main() {
    println!("cargo::rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    println!("cargo::rerun-if-changed=build.rs");
    let manifest = PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").unwrap_or_default());
    // The workspace root, two levels up from crates/drcbf-sim.
    let root = manifest
        .parent()
        .and_then(|p| p.parent())
        .map(PathBuf::from)
        .unwrap_or_default();
    let shim = root.join("build-support").join("mujoco-link");
    let Some(dir) = std::env::var_os("MUJOCO_DYNAMIC_LINK_DIR").map(PathBuf::from) else {
        println!("cargo::error=MUJOCO_DYNAMIC_LINK_DIR is not set: {FIX}");
        return;
    };
    // The repo's own setup: the real library lives in .mujoco/lib.
    let lib_dir = if dir == shim {
        root.join(".mujoco").join("lib")
    } else {
        dir
    };
    let real = lib_dir.join("libmujoco.so.3.17.0");
    let link = lib_dir.join("libmujoco.so");
    println!("cargo::rerun-if-changed={}", real.display());
    println!("cargo::rerun-if-changed={}", link.display());
    if !(real.is_file() || link.is_file()) {
        println!(
            "cargo::error=MuJoCo 3.17.0 not found in {}: {FIX}",
            lib_dir.display()
        );
        return;
    }
    println!("cargo::rustc-link-search=native={}", lib_dir.display());
    println!("cargo::rustc-link-arg=-Wl,-rpath,{}", lib_dir.display());
    println!("cargo::metadata=libdir={}", lib_dir.display());
}
