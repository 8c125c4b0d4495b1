//! A filter fed from observed data instead of its own noise model.
//!
//! The world's noise drifts (its mean grows from 0 to 0.15 over the run) but the
//! controller's model says `N(0, 0.05²)`. An empirical noise source —
//! `drcbf::filter::Empirical`, a sliding window over the last 100 observed values
//! of the noise — supplies the samples, and `SafetyFilter::step_with_sampler` uses
//! them in place of the filter's own draws (any type implementing
//! `drcbf::filter::Sampler` can; `step_with_samples` takes plain slices). The
//! example compares the DR-CBF risk `R(x)` it sees with both sources on the same
//! states of a unicycle passing an obstacle.
//!
//! Run: `cargo run --example observed_samples`

use drcbf::barrier::{Barrier, CircularObstacle};
use drcbf::dynamics::{rk4_step, Unicycle, UnicycleParams};
use drcbf::filter::{EmpiricalSampler, FilterConfig, FilterKind, Gains, Objective, SafetyFilter};
use drcbf::noise::Noise;
use drcbf::risk::Measure;
use nalgebra::DVector;
use rand::SeedableRng;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let n = 100;
    let cfg = |seed| FilterConfig {
        kind: FilterKind::DrCbf,
        measure: Measure::WassersteinBall {
            alpha: 0.95,
            epsilon: 0.01,
            support: None,
        },
        n_samples: n,
        noise: Noise::Gaussian {
            mean: 0.0,
            std: 0.05,
        },
        gains: vec![Gains { k1: 1.0, k2: 1.0 }],
        objective: Objective::MinNorm,
        seed,
        ..FilterConfig::default()
    };
    let obstacle =
        || -> Vec<Box<dyn Barrier>> { vec![Box::new(CircularObstacle::new("o", [1.5, 0.1], 0.4))] };
    let params = UnicycleParams::new([-1.0, -1.0, -2.0], [1.0, 1.0, 2.0])?;
    let model = Unicycle::new(params);
    let mut own = SafetyFilter::new(cfg(1), Box::new(Unicycle::new(params)), obstacle())?;
    let mut fed = SafetyFilter::new(cfg(1), Box::new(Unicycle::new(params)), obstacle())?;
    let mut world = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    // The last n observed noise values (1-dimensional), handed out oldest first and
    // repeated while the window is still filling up.
    let mut window = EmpiricalSampler::window(1, n)?;
    let dt = 0.01;
    let mut x = DVector::from_vec(vec![0.0, 0.0, 0.0]);
    let (mut worst_own, mut worst_fed) = (f64::NEG_INFINITY, f64::NEG_INFINITY);
    for k in 0..300 {
        let t = k as f64 * dt;
        let drift = 0.15 * t / 3.0;
        let w = Noise::Gaussian {
            mean: drift,
            std: 0.05,
        }
        .sample(&mut world);
        window.observe(&[w])?;
        let u_nom = [0.6, 0.0, 0.0];
        let a = own.step(t, x.as_slice(), Some(&u_nom))?;
        let b = fed.step_with_sampler(t, x.as_slice(), Some(&u_nom), &mut window)?;
        worst_own = worst_own.max(a.diagnostics.obstacles[0].risk);
        worst_fed = worst_fed.max(b.diagnostics.obstacles[0].risk);
        // Drive with the data-fed filter's input.
        x = rk4_step(&model, &x, &DVector::from_vec(b.u.clone()), dt);
    }
    println!(
        "largest R(x) seen along the same path: own N(0, 0.05²) samples {worst_own:.4}, \
         observed window {worst_fed:.4} (the window sees the drift: its R is larger)"
    );
    if worst_fed.is_nan() || worst_fed <= worst_own {
        return Err("the observed samples did not raise the risk estimate".into());
    }
    Ok(())
}
