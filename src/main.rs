//! The `drcbf` binary: the command line lives in the `drcbf-cli` crate.

fn main() -> std::process::ExitCode {
    drcbf_cli::main()
}
