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

/// ε for N samples at one confidence, chosen from the user's own data (M values of
/// the noise) rather than a known law.
#[derive(Debug, Clone, Serialize)]
pub struct DataEpsilonRow {
    /// Samples per set the filter will use.
    pub n: usize,
    /// Confidence 1 − β.
    pub confidence: f64,
    /// The DKW radius `D·sqrt(ln(2/β)/(2N))` of the support's width D: with
    /// probability ≥ 1 − β, `W1(P, P̂_N) ≤ ε` for every law P on the support (a
    /// finite-sample bound; it assumes only that P lies on the support).
    pub dkw: f64,
    /// The (1 − β) quantile of `W1(P̂_M, P̂*_N)` over `reps` bootstrap sets of N drawn
    /// with replacement from the data: the measured need with the data's empirical
    /// law standing in for P. An estimate, not a bound: it assumes the M values
    /// represent P (it is low for small M or heavy tails the data missed).
    pub bootstrap: f64,
    /// The median of the same.
    pub bootstrap_median: f64,
}

/// The data's calibration: the support used for DKW and where it came from, then a
/// row per N and confidence.
#[derive(Debug, Clone, Serialize)]
pub struct DataCalibration {
    /// Values in the data (M).
    pub m: usize,
    /// The support `[lo, hi]` the DKW radius uses.
    pub support: (f64, f64),
    /// `true` when the support was estimated as the data's range (then DKW's promise
    /// holds only if the law puts no mass outside it), `false` when declared.
    pub support_estimated: bool,
    /// Bootstrap sets per row.
    pub reps: usize,
    /// Seed of the bootstrap.
    pub seed: u64,
    /// One row per N and confidence.
    pub rows: Vec<DataEpsilonRow>,
}

/// Why data cannot be calibrated.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CalibrationError {
    /// Fewer than two values.
    #[error("calibration needs at least 2 samples, got {0}")]
    TooFew(usize),
    /// A NaN or infinite value.
    #[error("sample {index} = {value} is not finite")]
    NonFinite {
        /// Its index.
        index: usize,
        /// Its value.
        value: f64,
    },
    /// A value outside the declared support.
    #[error("sample {index} = {value} lies outside the declared support [{lo}, {hi}]: DKW's promise would not hold")]
    OutsideSupport {
        /// Its index.
        index: usize,
        /// Its value.
        value: f64,
        /// Lower bound.
        lo: f64,
        /// Upper bound.
        hi: f64,
    },
    /// All values are equal and no support was declared: the range has width 0.
    #[error("all samples are equal ({0}) and no support is declared: the estimated support has width 0; declare one")]
    Degenerate(f64),
    /// A bad N, confidence, support or `reps`.
    #[error("{0}")]
    Parameter(String),
}

/// W1 between two empirical laws of sorted values (equal weights within each):
/// `∫ |F_a − F_b|`, exact, over the merged breakpoints.
pub fn w1_between_sorted(a: &[f64], b: &[f64]) -> f64 {
    let (na, nb) = (a.len() as f64, b.len() as f64);
    let (mut i, mut j) = (0usize, 0usize);
    let mut prev = match (a.first(), b.first()) {
        (Some(x), Some(y)) => x.min(*y),
        _ => return 0.0,
    };
    let mut total = 0.0;
    while i < a.len() || j < b.len() {
        let next = match (a.get(i), b.get(j)) {
            (Some(x), Some(y)) => x.min(*y),
            (Some(x), None) => *x,
            (None, Some(y)) => *y,
            (None, None) => break,
        };
        total += (i as f64 / na - j as f64 / nb).abs() * (next - prev);
        while i < a.len() && a[i] <= next {
            i += 1;
        }
        while j < b.len() && b[j] <= next {
            j += 1;
        }
        prev = next;
    }
    total
}

/// ε from the user's own samples for each N of `ns` and confidence of
/// `confidences`: the DKW radius of the declared `support` (or of the data's range,
/// said so) and the bootstrap quantile (see [`DataEpsilonRow`]). Seeded; the same
/// inputs give the same numbers.
pub fn calibrate_from_samples(
    samples: &[f64],
    ns: &[usize],
    confidences: &[f64],
    support: Option<(f64, f64)>,
    reps: usize,
    seed: u64,
) -> Result<DataCalibration, CalibrationError> {
    use rand::Rng;
    if samples.len() < 2 {
        return Err(CalibrationError::TooFew(samples.len()));
    }
    if let Some(index) = samples.iter().position(|v| !v.is_finite()) {
        return Err(CalibrationError::NonFinite {
            index,
            value: samples[index],
        });
    }
    if reps == 0 || reps > 1_000_000 {
        return Err(CalibrationError::Parameter(format!(
            "reps = {reps} must be in 1..=1000000"
        )));
    }
    if let Some(n) = ns.iter().find(|n| **n == 0 || **n > 100_000) {
        return Err(CalibrationError::Parameter(format!(
            "n = {n} must be in 1..=100000"
        )));
    }
    if let Some(c) = confidences.iter().find(|c| !(**c > 0.0 && **c < 1.0)) {
        return Err(CalibrationError::Parameter(format!(
            "confidence = {c} must be in (0, 1)"
        )));
    }
    let mut sorted = samples.to_vec();
    sorted.sort_by(f64::total_cmp);
    let (lo_d, hi_d) = (sorted[0], sorted[sorted.len() - 1]);
    let (support, estimated) = match support {
        Some((lo, hi)) => {
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return Err(CalibrationError::Parameter(format!(
                    "support [{lo}, {hi}] must be finite with lo < hi"
                )));
            }
            if let Some(index) = samples.iter().position(|v| *v < lo || *v > hi) {
                return Err(CalibrationError::OutsideSupport {
                    index,
                    value: samples[index],
                    lo,
                    hi,
                });
            }
            ((lo, hi), false)
        }
        None if hi_d > lo_d => ((lo_d, hi_d), true),
        None => return Err(CalibrationError::Degenerate(lo_d)),
    };
    let mut rows = Vec::new();
    for &n in ns {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ (n as u64).rotate_left(32));
        let mut draw = vec![0.0; n];
        let mut w1s: Vec<f64> = (0..reps)
            .map(|_| {
                for d in draw.iter_mut() {
                    *d = sorted[rng.random_range(0..sorted.len())];
                }
                draw.sort_by(f64::total_cmp);
                w1_between_sorted(&sorted, &draw)
            })
            .collect();
        w1s.sort_by(f64::total_cmp);
        for &confidence in confidences {
            rows.push(DataEpsilonRow {
                n,
                confidence,
                dkw: premise::dkw_epsilon(support.1 - support.0, n, 1.0 - confidence),
                bootstrap: crate::stats::quantile(&w1s, confidence),
                bootstrap_median: crate::stats::quantile(&w1s, 0.5),
            });
        }
    }
    Ok(DataCalibration {
        m: samples.len(),
        support,
        support_estimated: estimated,
        reps,
        seed,
        rows,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn w1_between_empirical_laws_is_exact() {
        // Equal sizes: the sorted pairs' mean distance.
        let a = [0.0, 1.0, 2.0];
        let b = [0.5, 1.0, 4.0];
        assert!((w1_between_sorted(&a, &b) - (0.5 + 0.0 + 2.0) / 3.0).abs() < 1e-15);
        // Different sizes: {0, 1} against {0, 0.5, 1}: ∫|F − G| = 1/6 · 0.5 + 1/6 · 0.5.
        let w = w1_between_sorted(&[0.0, 1.0], &[0.0, 0.5, 1.0]);
        assert!((w - 1.0 / 6.0).abs() < 1e-15, "{w}");
        assert_eq!(w1_between_sorted(&a, &a), 0.0);
    }

    #[test]
    fn calibration_from_data_tracks_the_law_it_came_from() {
        use rand::SeedableRng;
        let law = Noise::Gaussian {
            mean: 0.0,
            std: 0.1,
        };
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut data = vec![0.0; 5000];
        law.fill(&mut rng, &mut data);
        let c = calibrate_from_samples(&data, &[100], &[0.95], None, 1000, 1).unwrap();
        let known = calibrate(&law, 100, 0.95, None, 1000, 1);
        let r = &c.rows[0];
        // The bootstrap of 5000 values is close to the need measured on the law.
        let rel = (r.bootstrap - known.measured).abs() / known.measured;
        assert!(
            rel < 0.15,
            "bootstrap {} vs law {}",
            r.bootstrap,
            known.measured
        );
        // DKW on the data's range is a bound: far above the need.
        assert!(c.support_estimated && r.dkw > 3.0 * r.bootstrap, "{c:?}");
        // Seeded.
        let again = calibrate_from_samples(&data, &[100], &[0.95], None, 1000, 1).unwrap();
        assert_eq!(again.rows[0].bootstrap, r.bootstrap);
        // Refusals name the problem.
        assert_eq!(
            calibrate_from_samples(&[1.0], &[10], &[0.9], None, 10, 1).unwrap_err(),
            CalibrationError::TooFew(1)
        );
        assert!(matches!(
            calibrate_from_samples(&[0.2, 0.2], &[10], &[0.9], None, 10, 1),
            Err(CalibrationError::Degenerate(_))
        ));
        assert!(matches!(
            calibrate_from_samples(&data, &[10], &[0.9], Some((-0.1, 0.1)), 10, 1),
            Err(CalibrationError::OutsideSupport { .. })
        ));
    }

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
