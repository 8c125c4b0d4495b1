//! `drcbf calibrate`: ε from data, the simulated (1 − β) quantile of W1(P, P̂_N)
//! next to the DKW bound, as a table or JSON.

use anyhow::{bail, Result};

use crate::args::{CalibrateArgs, Format};

/// Prints the calibration table of the scenario's true noise.
pub(crate) fn cmd_calibrate(a: CalibrateArgs) -> Result<()> {
    let scn = super::load_scenario(a.scenario.as_deref(), a.config.as_deref(), &a.set)?;
    if a.reps == 0 || a.reps > 1_000_000 {
        bail!("--reps {} must be in 1..=1000000", a.reps);
    }
    if let Some(n) = a.n.iter().find(|n| **n == 0 || **n > 100_000) {
        bail!("--n {n} must be in 1..=100000");
    }
    if let Some(c) = a.confidence.iter().find(|c| !(**c > 0.0 && **c < 1.0)) {
        bail!("--confidence {c} must be in (0, 1)");
    }
    let support = scn.filter.support.map(|[lo, hi]| (lo, hi));
    let mut rows = vec![];
    for &n in &a.n {
        for &c in &a.confidence {
            rows.push(drcbf_core::calibration::calibrate(
                &scn.true_noise,
                n,
                c,
                support,
                a.reps,
                a.seed,
            ));
        }
    }
    match a.format {
        Format::Json => outln!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({
                "scenario": scn.name,
                "true_noise": scn.true_noise,
                "support": scn.filter.support,
                "rows": rows,
            }))?
        ),
        Format::Table => {
            outln!(
                "scenario {} · true noise {:?} · support {:?} · {} sets per N · seed {}",
                scn.name,
                scn.true_noise,
                scn.filter.support,
                a.reps,
                a.seed
            );
            outln!("| N | 1 − β | median W1(P, P̂_N) | measured ε (1−β quantile) | DKW ε |");
            outln!("|---:|---:|---:|---:|---:|");
            for r in &rows {
                outln!(
                    "| {} | {} | {:.4} | {:.4} | {:.4} |",
                    r.n,
                    r.confidence,
                    r.median,
                    r.measured,
                    r.dkw
                );
            }
        }
    }
    Ok(())
}
