//! Risk and its sensitivities on your own data.
//!
//! Given samples `w_m` of a constraint's noise (here: 500 seeded Laplace draws,
//! standing in for logged residuals) and a nominal value `h`, this prints the
//! empirical CVaR and its worst case over a W1 ball, each with the weights
//! `π_m = ∂R/∂c_m` (the dual solution of its linear program, so `∇R = Σ π_m ∇c_m`
//! by the chain rule) and the radius sensitivity `∂R/∂ε`; the closed form is
//! checked against Clarabel's program on the same data.
//!
//! Run: `cargo run --example risk_on_your_data`

use drcbf::noise::Noise;
use drcbf::risk::{self, EvalPath, Measure, RiskInput, Support};
use rand::SeedableRng;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(42);
    let law = Noise::Laplace {
        mean: 0.0,
        scale: 0.1,
    };
    let w: Vec<f64> = (0..500).map(|_| law.sample(&mut rng)).collect();
    let h = -0.5;
    let c: Vec<f64> = w.iter().map(|wm| h + wm).collect();
    let input = RiskInput::new(&c).with_noise(&w);
    for (label, measure) in [
        ("empirical CVaR_0.95", Measure::Cvar { alpha: 0.95 }),
        (
            "worst CVaR_0.95 over W1 ball ε = 0.02, support [-1, 1]",
            Measure::WassersteinBall {
                alpha: 0.95,
                epsilon: 0.02,
                support: Some(Support { lo: -1.0, hi: 1.0 }),
            },
        ),
    ] {
        let cf = risk::estimate(&measure, &input, EvalPath::ClosedForm)?;
        let pr = risk::estimate(&measure, &input, EvalPath::Program)?;
        let nz = cf.pi.iter().filter(|p| **p > 1e-12).count();
        println!(
            "{label}: R = {:.6} (program {:.6}), VaR η = {:?}, {nz} of {} weights > 0, Σπ = {:.6}, ∂R/∂ε = {:.4}",
            cf.value,
            pr.value,
            cf.var,
            cf.pi.len(),
            cf.pi.iter().sum::<f64>(),
            cf.d_radius
        );
        if (cf.value - pr.value).abs() > 1e-6 * (1.0 + cf.value.abs()) {
            return Err(format!("{label}: closed form and program disagree").into());
        }
    }
    Ok(())
}
