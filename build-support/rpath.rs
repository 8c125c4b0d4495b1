// Shared by the build scripts of the packages whose binaries, tests or examples link
// MuJoCo: drcbf-sim's build script found the library and exported its folder; this
// embeds it as an rpath, so they run without LD_LIBRARY_PATH.
fn main() {
    println!("cargo::rerun-if-changed=build.rs");
    if let Some(dir) = std::env::var_os("DEP_DRCBF_MUJOCO_LIBDIR") {
        println!(
            "cargo::rustc-link-arg=-Wl,-rpath,{}",
            std::path::Path::new(&dir).display()
        );
    }
}
