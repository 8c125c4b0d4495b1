//! # drcbf — distributionally robust control barrier functions
//!
//! A Rust implementation of Chriat & Sun, *Wasserstein Distributionally Robust
//! Control Barrier Function using Conditional Value-at-Risk with Differentiable
//! Convex Programming*, and more.
//!
//! Safe means `h(x, w) ≤ 0` (the paper's sign convention). Each control step the
//! filter samples the noise `w_1..w_N`, forms `c_m = h(x, w_m)`, estimates a risk
//! `R(x) = ρ(c_1..c_N)` (CVaR, or its worst case over a Wasserstein ball around the
//! samples), differentiates it in the state, `∇R = Σ π_m ∇c_m` with `π_m = ∂ρ/∂c_m`
//! the optimal dual weights of the risk program, and solves a CLF-CBF quadratic
//! program whose barrier row `∇R·(f(x) + g(x)u) + κ R ≤ 0` keeps `R ≤ 0` forward
//! invariant.
//!
//! ## Layout
//! This crate is a facade over a workspace of crates with one-way layers
//! (`docs/architecture.md`): the math core `drcbf-core` (noise, premise, risk,
//! barriers, dynamics, filters, scenarios, metrics, batch records) is pure Rust over
//! plain vectors and never touches MuJoCo or Rerun; physics (`drcbf-sim`:
//! [`sim`], [`episode`], feature `mujoco`), recordings (`drcbf-record`: [`record`],
//! feature `rerun`), the application services over both (`drcbf-lab`: [`lab`],
//! feature `lab`) and the command line (`drcbf-cli`, feature `cli`) sit above it.
//! The paths below are the same as when drcbf was one crate.

pub use drcbf_core::{
    barrier, calibration, control, diffopt, dynamics, filter, fsio, metrics, noise, outcome,
    premise, risk, scenario, stats,
};

/// Monte-Carlo batches: the batch file, its plan, records and stores
/// (`drcbf-core`); with feature `lab`, the parallel runner and reports.
pub mod batch {
    pub use drcbf_core::batch::*;
    #[cfg(feature = "lab")]
    pub use drcbf_lab::report;
    #[cfg(feature = "lab")]
    pub use drcbf_lab::runner::{
        run_batch, run_batch_with, run_job, BatchOutcome, Progress, RunOptions, Silent,
    };
}

/// MuJoCo physics plant (feature `mujoco`): the `drcbf-sim` crate.
#[cfg(feature = "mujoco")]
pub use drcbf_sim as sim;

/// The closed loop in MuJoCo (feature `mujoco`); with feature `lab`, its
/// recording observer as [`episode::recording`].
#[cfg(feature = "mujoco")]
pub mod episode {
    #[cfg(feature = "lab")]
    pub use drcbf_lab::recording;
    pub use drcbf_sim::episode::*;
}

/// Rerun recordings (feature `rerun`): the `drcbf-record` crate.
#[cfg(feature = "rerun")]
pub use drcbf_record as record;

/// The application services (feature `lab`): the `drcbf-lab` crate.
#[cfg(feature = "lab")]
pub use drcbf_lab as lab;

pub mod error;
pub use error::{Error, Result};
