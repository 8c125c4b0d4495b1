//! The markdown table of a report: one row per cell.

use std::fmt::Write as _;

use super::cells::CellStats;

/// The markdown table of a set of cells.
pub fn markdown(cells: &[CellStats]) -> String {
    let mut s = String::new();
    // The mismatch column only when a cell has one: tables of batches without the
    // axis stay as they were.
    let show_mismatch = cells.iter().any(|c| c.mismatch != "none");
    let _ = writeln!(
        s,
        "| scenario | filter | measure | α | ε | N_s | samples |{} shift |",
        if show_mismatch { " mismatch |" } else { "" }
    );
    s.pop();
    let _ = writeln!(
        s,
        " W1 to nominal | episodes (distinct) | P ≤ 1−α every step | premise held | theorem violations | P > 1−α outside premise | W1 to samples | success | collision | max P_true | worst max P_true | min clearance [m] | worst min clearance [m] | time to goal [s] / RMSE [m] | path [m] | relaxed | p50 / p99 [µs] |"
    );
    let _ = writeln!(
        s,
        "|---|---|---|---|---|---|---|{}---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
        if show_mismatch { "---|" } else { "" }
    );
    for c in cells {
        let perf = if c.time_to_goal_secs.n > 0 {
            c.time_to_goal_secs.cell(2)
        } else {
            c.tracking_rmse_m.cell(3)
        };
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {:.4} | {} ({}){} | {} | {} | {} | {} | {} | {} | {} | {} | {:.3} | {} | {:.3} | {} | {} | {} | {:.1} / {:.1} |",
            c.scenario,
            c.filter.as_str(),
            drcbf_core::batch::measure_or_dash::label(c.measure),
            c.alpha,
            // What the cell's filter does not read is not shown as if it did.
            match c.measure {
                Some(m) if drcbf_core::batch::uses_epsilon(m) => c.epsilon.to_string(),
                _ => "-".to_owned(),
            },
            if c.measure.is_some() {
                c.n_samples.to_string()
            } else {
                "-".to_owned()
            },
            if show_mismatch {
                format!("{} | {}", c.samples, c.mismatch)
            } else {
                c.samples.clone()
            },
            c.shift,
            c.shift_w1,
            c.episodes,
            c.distinct_trajectories,
            if c.failed > 0 { format!(" ({} failed)", c.failed) } else { String::new() },
            c.kept_every_step.cell(3),
            // A baseline's own premise and defects, its coverage check beside them.
            match &c.baseline {
                Some(b) => {
                    let all = b.check.held + b.check.failed + b.check.undecided;
                    if all > 0 {
                        format!("{:.3} ({})", b.check.held as f64 / all as f64, b.check.measure)
                    } else {
                        "–".to_owned()
                    }
                }
                None if c.premise_held_share.is_finite() => format!("{:.3}", c.premise_held_share),
                None => "–".to_owned(),
            },
            match &c.baseline {
                Some(b) if b.coverage_violated => format!("{} · coverage EXCEEDED", b.check.defects()),
                Some(b) => b.check.defects().to_string(),
                None => c.theorem_violations.to_string(),
            },
            c.baseline
                .as_ref()
                .map_or(c.violations_outside_premise, |b| b.check.exceed_outside),
            c.w1_to_samples.cell(4),
            c.success.cell(3),
            c.collision.cell(3),
            c.max_p_violation.cell(3),
            c.worst_max_p_violation,
            c.min_clearance_m.cell(3),
            c.worst_min_clearance_m,
            perf,
            c.path_length_m.cell(2),
            c.relaxed_steps,
            c.latency_p50_us,
            c.latency_p99_us
        );
    }
    s
}
