//! Choosing the Wasserstein radius ε from data.
//!
//! The guarantee needs `W1(P, P̂_N) ≤ ε` for the law `P` the samples come from.
//! Two ways to pick ε for N samples and a confidence `1 − β`:
//!
//! * **A finite-sample bound** (any law on a support of width D): by the
//!   Dvoretzky–Kiefer–Wolfowitz inequality and `W1 ≤ D·sup|F̂_N − F|`,
//!   `ε = D·sqrt(ln(2/β)/(2N))` covers P with probability ≥ 1 − β
//!   ([`crate::premise::dkw_epsilon`]). It assumes nothing about P but is loose.
//! * **The measured need** for a known law: the `(1 − β)` quantile of
//!   `W1(P, P̂_N)` over many simulated sample sets, each W1 exact
//!   ([`crate::premise::w1_to_empirical`]). Tight, but only for that law.
//!
//! [`calibrate`] reports both side by side.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::noise::Noise;
use crate::premise;

/// ε for N samples at one confidence: the measured quantile and the DKW bound.
#[derive(Debug, Clone, Serialize)]
pub struct EpsilonRow {
    /// Samples per set.
    pub n: usize,
    /// Confidence 1 − β.
    pub confidence: f64,
    /// The (1 − β) quantile of W1(P, P̂_N) over `reps` simulated sets.
    pub measured: f64,
    /// The median of W1(P, P̂_N) (the typical sampling gap).
    pub median: f64,
    /// The DKW radius `D·sqrt(ln(2/β)/(2N))` (NaN without a support width).
    pub dkw: f64,
    /// Simulated sets.
    pub reps: usize,
    /// Seed of the simulation.
    pub seed: u64,
}

/// The `(1 − β)` quantile (nearest rank) and the median of `W1(P, P̂_N)` over
/// `reps` seeded sets of N draws from `law`, next to the DKW radius for a support of
/// width `width` (`None`: no bound). Draws are clamped into `support` when one is
/// given, as the controller's samples are.
pub fn calibrate(
    law: &Noise,
    n: usize,
    confidence: f64,
    support: Option<(f64, f64)>,
    reps: usize,
    seed: u64,
) -> EpsilonRow {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut buf = vec![0.0; n];
    let mut calc = premise::W1ToSamples::new();
    let mut w1s: Vec<f64> = (0..reps)
        .map(|_| {
            law.fill(&mut rng, &mut buf);
            match support {
                Some((lo, hi)) => {
                    buf.iter_mut().for_each(|w| *w = w.clamp(lo, hi));
                    calc.w1_clamped(law, &buf, (lo, hi))
                }
                None => calc.w1(law, &buf),
            }
        })
        .collect();
    w1s.sort_by(f64::total_cmp);
    let rank = |q: f64| crate::stats::quantile(&w1s, q);
    EpsilonRow {
        n,
        confidence,
        measured: rank(confidence),
        median: rank(0.5),
        dkw: support.map_or(f64::NAN, |(lo, hi)| {
            premise::dkw_epsilon(hi - lo, n, 1.0 - confidence)
        }),
        reps,
        seed,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_measured_need_is_below_the_dkw_bound_and_shrinks_like_one_over_root_n() {
        let law = Noise::Gaussian {
            mean: 0.0,
            std: 0.1,
        };
        let sup = Some((-0.5, 0.5));
        let a = calibrate(&law, 25, 0.95, sup, 400, 1);
        let b = calibrate(&law, 400, 0.95, sup, 400, 1);
        assert!(a.measured < a.dkw && b.measured < b.dkw, "{a:?} {b:?}");
        // 16× the samples: the gap shrinks by about 4 (W1 of an empirical law ~ N^-1/2).
        let ratio = a.measured / b.measured;
        assert!(ratio > 3.0 && ratio < 5.3, "{ratio}");
        assert!(a.median < a.measured);
        // The same seed gives the same numbers.
        let again = calibrate(&law, 25, 0.95, sup, 400, 1);
        assert_eq!(a.measured, again.measured);
    }
}
