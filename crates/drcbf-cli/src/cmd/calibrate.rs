//! `drcbf calibrate`: ε from data, the simulated (1 − β) quantile of W1(P, P̂_N)
//! next to the DKW bound, as a table or JSON.

use anyhow::Result;

use crate::args::{CalibrateArgs, Format};

/// Prints the calibration table of the user's samples, or of the scenario's true noise.
pub(crate) fn cmd_calibrate(a: CalibrateArgs) -> Result<()> {
    if let Some(src) = a.samples.as_deref() {
        return calibrate_samples(&a, src);
    }
    // `--support` means the same for a scenario as for samples: it is checked (a
    // garbage value was ignored here) and becomes the scenario's filter.support.
    let mut set = a.set.clone();
    if let Some(s) = a.support.as_deref() {
        let [lo, hi] = super::samples::parse_support(s)?;
        set.push(format!("filter.support=[{lo:?}, {hi:?}]"));
    }
    let scn = super::load_scenario(a.scenario.as_deref(), a.config.as_deref(), &set)?;
    let rows = drcbf_lab::calibrate::scenario_table(&scn, &a.n, &a.confidence, a.reps, a.seed)?;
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
            let support = match scn.filter.support {
                Some([lo, hi]) => format!("[{lo}, {hi}]"),
                None => "none declared (filter.support)".to_owned(),
            };
            outln!(
                "scenario {} · the world's noise {} · support {support} · {} simulated sets per N · seed {}",
                scn.name,
                scn.true_noise.label(),
                a.reps,
                a.seed
            );
            outln!("measured ε: the (1 − β) quantile of W1(P, P̂_N) for this law, exact for it; DKW ε: a bound for any law on the support");
            outln!("| N | 1 − β | median W1(P, P̂_N) | measured ε | DKW ε |");
            outln!("|---:|---:|---:|---:|---:|");
            for r in &rows {
                let dkw = if r.dkw.is_finite() {
                    format!("{:.4}", r.dkw)
                } else {
                    "– (no support)".to_owned()
                };
                outln!(
                    "| {} | {} | {:.4} | {:.4} | {dkw} |",
                    r.n,
                    r.confidence,
                    r.median,
                    r.measured
                );
            }
            if scn.filter.support.is_none() {
                outln!("DKW needs a support: --set 'filter.support=[LO, HI]'; to calibrate from your own data, drcbf calibrate --samples FILE");
            }
        }
    }
    Ok(())
}

/// `drcbf calibrate --samples FILE`: ε from the user's own data.
fn calibrate_samples(a: &CalibrateArgs, src: &str) -> Result<()> {
    let data = super::samples::read_samples(src)?;
    let support = a
        .support
        .as_deref()
        .map(super::samples::parse_support)
        .transpose()?
        .map(|[lo, hi]| (lo, hi));
    let c = drcbf_core::calibration::calibrate_from_samples(
        &data,
        &a.n,
        &a.confidence,
        support,
        a.reps,
        a.seed,
    )
    .map_err(|e| anyhow::anyhow!("{src}: {e}"))?;
    match a.format {
        Format::Json => outln!("{}", serde_json::to_string_pretty(&c)?),
        Format::Table => {
            let (lo, hi) = c.support;
            let how = if c.support_estimated {
                "estimated as the data's range: DKW's promise holds only if the noise never leaves it (declare it with --support LO,HI)"
            } else {
                "declared"
            };
            outln!(
                "{src}: M = {} samples · support [{lo}, {hi}] {how} · {} bootstrap sets per N · seed {}",
                c.m,
                c.reps,
                c.seed
            );
            outln!("DKW ε: with probability ≥ 1 − β, W1(P, P̂_N) ≤ ε for every law on the support (a finite-sample bound)");
            outln!("bootstrap ε: the (1 − β) quantile of W1 between your data and N values resampled from it (an estimate; low when M is small or the data missed the tails)");
            outln!("| N | 1 − β | DKW ε | bootstrap ε | bootstrap median |");
            outln!("|---:|---:|---:|---:|---:|");
            for r in &c.rows {
                outln!(
                    "| {} | {} | {:.4} | {:.4} | {:.4} |",
                    r.n,
                    r.confidence,
                    r.dkw,
                    r.bootstrap,
                    r.bootstrap_median
                );
            }
        }
    }
    Ok(())
}
