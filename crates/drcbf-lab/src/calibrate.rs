//! Calibration of ε for a scenario's true noise (`drcbf calibrate <scenario>`):
//! for each sample count N and confidence 1 − β, the simulated (1 − β) quantile of
//! W1(P, P̂_N) beside the DKW bound of the declared support.

use drcbf_core::calibration::{calibrate, EpsilonRow};
use drcbf_core::scenario::Scenario;

use crate::error::LabError;

/// The most repetitions, and the largest N, a table takes (bounded work).
pub const MAX_REPS: usize = 1_000_000;
/// The largest sample count of a row.
pub const MAX_N: usize = 100_000;

/// One row per `(n, confidence)`, in that order, for `scn`'s true noise and the
/// support it declares (`filter.support`), each seeded by `seed`.
pub fn scenario_table(
    scn: &Scenario,
    ns: &[usize],
    confidences: &[f64],
    reps: usize,
    seed: u64,
) -> Result<Vec<EpsilonRow>, LabError> {
    if reps == 0 || reps > MAX_REPS {
        return Err(LabError::OutOfRange {
            name: "--reps",
            value: reps.to_string(),
            range: "1..=1000000",
        });
    }
    if let Some(n) = ns.iter().find(|n| **n == 0 || **n > MAX_N) {
        return Err(LabError::OutOfRange {
            name: "--n",
            value: n.to_string(),
            range: "1..=100000",
        });
    }
    if let Some(c) = confidences.iter().find(|c| !(**c > 0.0 && **c < 1.0)) {
        return Err(LabError::OutOfRange {
            name: "--confidence",
            value: c.to_string(),
            range: "(0, 1)",
        });
    }
    let support = scn.filter.support.map(|[lo, hi]| (lo, hi));
    let mut rows = Vec::with_capacity(ns.len() * confidences.len());
    for &n in ns {
        for &c in confidences {
            rows.push(calibrate(&scn.true_noise, n, c, support, reps, seed));
        }
    }
    Ok(rows)
}
