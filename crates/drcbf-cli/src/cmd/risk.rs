//! `drcbf risk`: a risk estimator applied to the user's samples (a file or
//! standard input), printed as a table or JSON.

use std::io::Write;

use anyhow::{anyhow, bail, Result};

use super::samples::{parse_support, read_samples};

use drcbf_core::risk::{self, Measure};

use crate::args::{Format, RiskArgs};

/// Checks the options the measure does not read, which the risk layer never sees
/// (`--measure mean --alpha 1.5` used to pass); the ones it reads are checked by the
/// risk layer, whose messages the Python package shares.
fn check_unused_options(a: &RiskArgs, support: Option<[f64; 2]>) -> Result<()> {
    use drcbf_core::risk::MAX_MAGNITUDE;
    if let Some((name, value, range)) = a
        .measure
        .unused_out_of_range(a.alpha, a.lambda, a.epsilon, a.delta, support)
    {
        let shown = match (name, support) {
            ("support", Some([lo, hi])) => format!("{lo},{hi}"),
            _ => format!("{value:?}"),
        };
        let (op, verb) = if name == "support" {
            (" ", "must be")
        } else {
            (" = ", "must lie in")
        };
        bail!(
            "--{name}{op}{shown} {verb} {range} (checked although `{}` does not use it)",
            a.measure.as_str()
        );
    }
    if a.h.is_nan() || a.h.abs() > MAX_MAGNITUDE {
        bail!("--h = {:?} must be finite, within ±1e150", a.h);
    }
    Ok(())
}

pub(crate) fn cmd_risk(a: RiskArgs) -> Result<()> {
    let name = a.measure;
    let support = a.support.as_deref().map(parse_support).transpose()?;
    check_unused_options(&a, support)?;
    let measure: Measure = name
        .build(a.alpha, a.lambda, a.epsilon, a.delta, support)
        .map_err(|e| anyhow!("{e}"))?;
    let w = read_samples(&a.samples)?;
    let c: Vec<f64> = w.iter().map(|wi| a.h + wi).collect();
    let path = a.path;
    let input = risk::RiskInput::new(&c).with_noise(&w);
    let est = risk::estimate(&measure, &input, path)?;
    let path_s = est.path.as_str();
    let status = match &est.status {
        risk::SolveStatus::ClosedForm => "closed-form".to_owned(),
        risk::SolveStatus::Clarabel { status, iterations } => {
            format!("{status} ({iterations} iterations)")
        }
    };
    let us = est.solve_time.as_secs_f64() * 1e6;
    let mut out = std::io::stdout().lock();
    match a.format {
        Format::Json => {
            let j = serde_json::json!({
                "measure": name.as_str(),
                "value": est.value,
                "var": est.var,
                "weights": est.pi,
                "path": path_s,
                "status": status,
                "solve_time_us": us,
                "n": c.len(),
                "nonunique": est.nonunique,
            });
            writeln!(out, "{j}")?;
        }
        Format::Table => {
            writeln!(out, "measure        {}", name.as_str())?;
            writeln!(out, "N              {}", c.len())?;
            writeln!(out, "value          {:.10}", est.value)?;
            match est.var {
                Some(v) => writeln!(out, "VaR (eta)      {v:.10}")?,
                None => writeln!(out, "VaR (eta)      -")?,
            }
            writeln!(out, "path           {path_s}")?;
            writeln!(out, "status         {status}")?;
            writeln!(out, "solve time     {us:.2} us")?;
            writeln!(out, "non-unique     {}", est.nonunique)?;
            let nz = est.pi.iter().filter(|p| **p > 1e-9).count();
            writeln!(out, "weights > 0    {nz} of {}", est.pi.len())?;
        }
    }
    Ok(())
}
