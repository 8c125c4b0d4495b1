//! The terminal table of `drcbf run`: one row per controller, then the theorem
//! check and, for tracking scenarios, the path-following lines.

use std::io::Write;

use anyhow::Result;

/// Prints the summary table of the episodes `s` of `scn`.
pub(super) fn print_summary(
    scn: &drcbf_core::scenario::Scenario,
    s: &[drcbf_sim::episode::EpisodeSummary],
) -> Result<()> {
    outln!(
        "scenario {} · seed {} · true-noise shift W1 = {:.4} · α = {}",
        scn.name,
        scn.seed,
        scn.shift_w1(),
        scn.filter.alpha
    );
    outln!(
        "{:<18} {:<10} {:>9} {:>9} {:>9} {:>9} {:>9} {:>10} {:>9} {:>8} {:>9} {:>9}",
        "controller",
        "outcome",
        "min clr m",
        "viol stp",
        "R>0 stp",
        "max P",
        "collis",
        "goal s/rmse",
        "effort",
        "relaxed",
        "p50 us",
        "p99 us"
    );
    for e in s {
        let perf = match (e.time_to_goal_secs, e.tracking_rmse_m) {
            (Some(t), _) => format!("{t:.2} s"),
            (None, Some(r)) => format!("{r:.3} m"),
            _ => "-".to_owned(),
        };
        outln!(
            "{:<18} {:<10} {:>9.4} {:>9} {:>9} {:>9.4} {:>9} {:>10} {:>9.3} {:>8} {:>9.1} {:>9.1}",
            e.controller,
            e.outcome.as_str(),
            e.min_clearance_m,
            e.steps_violating,
            e.risk_positive_steps,
            e.max_p_violation,
            e.collision_steps,
            perf,
            e.control_effort,
            e.relaxed_steps,
            e.latency_p50_us,
            e.latency_p99_us
        );
    }
    // The theorem check: among obstacle-steps where the guarantee's premise held
    // (W1 to the samples ≤ ε, no mass outside the support, R ≤ 0), none may have
    // P_true > 1 − α.
    for e in s {
        outln!(
            "{:<18} premise held on {} of {} obstacle-steps · theorem violations {} · P_true > 1 − α outside the premise {} · W1 to samples mean {:.4} max {:.4}",
            e.controller,
            e.premise_held,
            e.premise_held + e.premise_failed,
            e.theorem_violations,
            e.violations_outside_premise,
            e.mean_w1_to_samples,
            e.max_w1_to_samples
        );
        if let Some(first) = &e.first_theorem_violation {
            let _ = writeln!(
                std::io::stderr(),
                "THEOREM CHECK FAILED for {}: {} violations, first at {first}",
                e.controller,
                e.theorem_violations
            );
        }
    }
    // Path following against the reference circle (tracking scenarios).
    for e in s {
        if let Some(p) = &e.path {
            let dev: Vec<String> = p
                .obstacle_deviation_m
                .iter()
                .map(|d| format!("{d:.3}"))
                .collect();
            outln!(
                "{:<18} path: cross-track RMSE {:.4} m (away from obstacles {:.4} m) · the path just clearing each barrier: {:.4} m per lap, {:.4} m with this filter's margin (radii {}) · laps {:.2} · deviation at obstacles [{}] m · stuck {} time(s), {:.2} s",
                e.controller,
                p.cross_track_rmse_m,
                p.cross_track_rmse_away_m,
                p.clearing_path_rmse_m,
                p.clearing_path_dr_rmse_m,
                p.effective_radius_m
                    .iter()
                    .map(|r| format!("{r:.3}"))
                    .collect::<Vec<_>>()
                    .join(", "),
                p.laps,
                dev.join(", "),
                p.stuck_events.len(),
                p.stuck_secs
            );
        }
    }
    Ok(())
}
