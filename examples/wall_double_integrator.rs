//! Your own dynamics and barrier, filtered by the high-order DR-CBF.
//!
//! A planar double integrator `ẍ = u` (state `(pₓ, p_y, vₓ, v_y)`, |u| ≤ 2 m/s²)
//! is pushed by its nominal controller towards `pₓ = 3` through a wall at
//! `pₓ = 1`, whose position is uncertain: `h(x, w) = pₓ − (1 − w) ≤ 0` with
//! `w ~ N(0, 0.05²)` (the wall may be closer). The model implements only
//! `ControlAffine`'s `f`, `g`, `∂f/∂x` and input box; the barrier only `Barrier`'s
//! math (value, gradient, Hessian, noise dimension, how the noise enters — here
//! additively). The filter derives the relative degree itself: `∇h·g = 0` but
//! `∇(L_f h)·g ≠ 0`, so it is 2, and the filter is `ho-dr-cbf` (the exact
//! high-order DR-CBF on the worst-case CVaR over a W1 ball). The example integrates the closed loop with
//! RK4 and prints the closest approach: the filtered robot stops short of the
//! nominal wall by the risk's margin — the noise's upper tail (CVaR₀.₉₅ of
//! N(0, 0.05²) ≈ 0.10 m) plus the ball's `ε/(1 − α)` = 0.2 m — and the
//! approach slack the class-K gains leave (it printed 0.302 m).
//!
//! Run: `cargo run --example wall_double_integrator`

use drcbf::barrier::{Barrier, NoiseEntry};
use drcbf::dynamics::{rk4_step, ControlAffine};
use drcbf::filter::{FilterConfig, FilterKind, Gains, Objective, SafetyFilter};
use drcbf::noise::Noise;
use drcbf::risk::Measure;
use nalgebra::{DMatrix, DVector};

/// `ẋ = (v, 0) + (0, I) u`.
struct DoubleIntegrator;

impl ControlAffine for DoubleIntegrator {
    fn state_dim(&self) -> usize {
        4
    }
    fn input_dim(&self) -> usize {
        2
    }
    fn f(&self, x: &DVector<f64>) -> DVector<f64> {
        DVector::from_vec(vec![x[2], x[3], 0.0, 0.0])
    }
    fn g(&self, _x: &DVector<f64>) -> DMatrix<f64> {
        let mut g = DMatrix::zeros(4, 2);
        g[(2, 0)] = 1.0;
        g[(3, 1)] = 1.0;
        g
    }
    fn jac_f(&self, _x: &DVector<f64>) -> DMatrix<f64> {
        let mut j = DMatrix::zeros(4, 4);
        j[(0, 2)] = 1.0;
        j[(1, 3)] = 1.0;
        j
    }
    fn input_bounds(&self) -> (DVector<f64>, DVector<f64>) {
        (
            DVector::from_element(2, -2.0),
            DVector::from_element(2, 2.0),
        )
    }
}

/// `h(x, w) = pₓ − (wall − w)`: safe while `h ≤ 0`.
#[derive(Debug)]
struct Wall {
    at_m: f64,
}

impl Barrier for Wall {
    fn name(&self) -> &str {
        "wall"
    }
    fn noise_dim(&self) -> usize {
        1
    }
    fn value(&self, x: &[f64], w: &[f64]) -> f64 {
        x[0] - (self.at_m - w[0])
    }
    fn gradient(&self, x: &[f64], _w: &[f64], grad: &mut [f64]) {
        grad.fill(0.0);
        grad[0] = 1.0;
        debug_assert_eq!(grad.len(), x.len());
    }
    fn hessian(&self, _x: &[f64], _w: &[f64], hess: &mut [f64]) {
        hess.fill(0.0);
    }
    fn noise_entry(&self, _x: &[f64]) -> NoiseEntry {
        NoiseEntry::Additive
    }
    // No `shape()`: a wall is not drawn, and the filter needs none of it.
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let cfg = FilterConfig {
        kind: FilterKind::HoDrCbfExact,
        measure: Measure::WassersteinBall {
            alpha: 0.95,
            epsilon: 0.01,
            support: None,
        },
        n_samples: 200,
        noise: Noise::Gaussian {
            mean: 0.0,
            std: 0.05,
        },
        gains: vec![Gains { k1: 2.0, k2: 2.0 }],
        objective: Objective::MinNorm,
        seed: 7,
        ..FilterConfig::default()
    };
    let wall = Wall { at_m: 1.0 };
    let mut filter = SafetyFilter::new(cfg, Box::new(DoubleIntegrator), vec![Box::new(wall)])?;
    assert_eq!(
        filter.relative_degree(),
        2,
        "derived from ∇h·g = 0, ∇(L_f h)·g ≠ 0"
    );
    let model = DoubleIntegrator;
    let dt = 0.01;
    let mut x = DVector::from_vec(vec![0.0, 0.0, 0.0, 0.0]);
    let mut closest = f64::INFINITY;
    for k in 0..600 {
        // Nominal: a PD pull to pₓ = 3 (through the wall), p_y = 0.
        let u_nom = [2.0 * (3.0 - x[0]) - 2.0 * x[2], -2.0 * x[1] - 2.0 * x[3]];
        let out = filter.step(k as f64 * dt, x.as_slice(), Some(&u_nom))?;
        let u = DVector::from_vec(out.u.clone());
        x = rk4_step(&model, &x, &u, dt);
        closest = closest.min(1.0 - x[0]);
    }
    println!(
        "double integrator vs uncertain wall (ho-dr-cbf, α = 0.95, ε = 0.01, N = 200, seed 7): \
         closest approach {closest:.4} m, final pₓ = {:.4} m",
        x[0]
    );
    // The filter keeps the worst-case CVaR ≤ 0 (forward invariance of R ≤ 0 in
    // continuous time, for its samples): the robot must stay short of the nominal
    // wall by at least that margin, ≈ 0.30 m.
    if closest.is_nan() || closest <= 0.25 {
        return Err(format!("the wall was approached to {closest} m").into());
    }
    Ok(())
}
