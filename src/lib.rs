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
//! The math core — [`dynamics`], [`barrier`], [`risk`], [`diffopt`], [`filter`],
//! [`control`] — is pure Rust over plain vectors: it never touches MuJoCo or Rerun.
//! Physics ([`sim`], feature `mujoco`) and recordings ([`record`], feature `rerun`)
//! sit at the edges.

pub mod barrier;
pub mod batch;
pub mod calibration;
pub mod control;
pub mod diffopt;
pub mod dynamics;
#[cfg(feature = "mujoco")]
pub mod episode;
pub mod error;
pub mod filter;
pub mod fsio;
pub mod noise;
pub mod outcome;
pub mod premise;
#[cfg(feature = "rerun")]
pub mod record;
pub mod risk;
pub mod scenario;
#[cfg(feature = "mujoco")]
pub mod sim;
pub mod stats;

pub use error::{Error, Result};
