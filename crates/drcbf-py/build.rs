//! Build script: the extension module finds MuJoCo where the `mujoco` wheel it
//! depends on installs it, `site-packages/mujoco/libmujoco.so.3.17.0`, beside
//! `site-packages/drcbf/` — one MuJoCo for drcbf and the user's `import mujoco`.
fn main() {
    println!("cargo::rerun-if-changed=build.rs");
    println!("cargo::rustc-link-arg-cdylib=-Wl,-rpath,$ORIGIN/../mujoco");
}
