//! # drcbf-core — the math core of drcbf
//!
//! Safe means `h(x, w) ≤ 0` (the paper's sign convention). Each control step the
//! filter samples the noise `w_1..w_N`, forms `c_m = h(x, w_m)`, estimates a risk
//! `R(x) = ρ(c_1..c_N)` (CVaR, or its worst case over a Wasserstein ball around the
//! samples), differentiates it in the state, `∇R = Σ π_m ∇c_m` with `π_m = ∂ρ/∂c_m`
//! the optimal dual weights of the risk program, and solves a CLF-CBF quadratic
//! program whose barrier row `∇R·(f(x) + g(x)u) + κ R ≤ 0` keeps `R ≤ 0` forward
//! invariant.
//!
//! This crate is pure Rust over plain vectors (nalgebra, clarabel, rand): it knows
//! no MuJoCo, Rerun or command line. Its modules, from the bottom up (a module
//! imports only those before it; `scripts/check-layers` keeps it so):
//!
//! - leaves: [`error`] (the parameter error and the range rules), [`stats`], [`outcome`], [`fsio`]
//! - [`noise`] (laws, sampling, distances), [`dynamics`], [`diffopt`], [`barrier`]
//! - [`premise`] (the ambiguity set and the world's violation probability),
//!   [`calibration`], [`risk`]
//! - [`filter`], [`control`]
//! - [`scenario`], [`metrics`] (what an episode measures), [`batch`] (batch files,
//!   identities, records, stores)

pub mod barrier;
pub mod batch;
pub mod calibration;
pub mod control;
pub mod diffopt;
pub mod dynamics;
pub mod error;
pub mod filter;
pub mod fsio;
pub mod inputs;
pub mod memory;
pub mod metrics;
pub mod noise;
pub mod outcome;
pub mod premise;
pub mod risk;
pub mod scenario;
pub mod stats;

pub use error::ParamError;
