//! The terminal table of `drcbf run`: the settings that decide the episodes (risk
//! layer, where the samples come from, the world's noise), one row per controller,
//! then each controller's premise line and, for tracking scenarios, the
//! path-following lines. Every column is defined in `docs/cli.md` ("Reading the
//! output").

use std::io::Write;

use anyhow::Result;

use drcbf_core::filter::{FilterKind, SampleSource};
use drcbf_core::scenario::{Epsilon, MeasureName, Realise, Scenario};
use drcbf_sim::episode::EpisodeSummary;

/// Whether the filter has a risk layer (it samples the noise).
fn has_risk(kind: FilterKind) -> bool {
    !matches!(kind, FilterKind::Cbf | FilterKind::None)
}

/// The measures with an ambiguity set around the samples, whose `R ≤ 0` says
/// something of the world's law when it lies in the set.
fn has_premise(m: MeasureName) -> bool {
    matches!(
        m,
        MeasureName::WassersteinBall | MeasureName::WassersteinPenalty | MeasureName::PaperCase2
    )
}

/// The header: scenario and seed, the risk layer's settings, the samples' source
/// and the world's noise.
pub(super) fn header(scn: &Scenario, kinds: &[FilterKind]) -> Vec<String> {
    let f = &scn.filter;
    let mut lines = vec![format!(
        "scenario {} · seed {} · α = {}",
        scn.name, scn.seed, f.alpha
    )];
    if kinds.iter().any(|k| has_risk(*k)) {
        let eps = if f.measure == MeasureName::WassersteinBall {
            match f.epsilon {
                Epsilon::Value(v) => format!("ε = {v} (given)"),
                Epsilon::Confidence { confidence } => format!(
                    "ε = {:.4} (DKW at confidence {confidence} for N and the support's width)",
                    f.epsilon_value()
                ),
            }
        } else {
            format!("ε unused by `{}`", f.measure.as_str())
        };
        let support = f
            .support
            .map(|[lo, hi]| format!(" · support [{lo}, {hi}]"))
            .unwrap_or_default();
        lines.push(format!(
            "risk layer: measure {} · {eps} · N = {} samples a step{support}",
            f.measure.as_str(),
            f.n_samples
        ));
        let source = match f.samples {
            SampleSource::Nominal => format!(
                "drawn from the controller's nominal law ({}), not the world's",
                scn.controller_noise.label()
            ),
            SampleSource::World => "drawn from the world's law each step".to_owned(),
            SampleSource::Window => {
                "the last N noise values the world realised (topped up from the nominal law)"
                    .to_owned()
            }
        };
        lines.push(format!(
            "samples (filter.samples = {}): {source}",
            f.samples.as_str()
        ));
    }
    let realised = match scn.world.realise {
        Realise::Off => {
            "not realised in MuJoCo (world.realise = off): it enters P_true and the premise only"
        }
        Realise::PerStep => "realised in MuJoCo each step (world.realise = per-step)",
        Realise::PerEpisode => "realised in MuJoCo once per episode (world.realise = per-episode)",
    };
    lines.push(match scn.world.adversary {
        Some(a) => format!(
            "world noise: {} r = {} — each step the worst law in the W1 ball of radius r around the controller's own samples{} · {realised}",
            a.kind_name(),
            a.radius(),
            if scn.shift_start_secs > 0.0 {
                format!(" (from t = {} s)", scn.shift_start_secs)
            } else {
                String::new()
            }
        ),
        None => format!(
            "world noise: {} · W1 = {:.4} from the nominal · {realised}",
            scn.true_noise.label(),
            scn.shift_w1()
        ),
    });
    lines
}

/// Prints the summary table of the episodes `s` of `scn` (run with `kinds`, in order).
pub(super) fn print_summary(
    scn: &Scenario,
    kinds: &[FilterKind],
    s: &[EpisodeSummary],
) -> Result<()> {
    for l in header(scn, kinds) {
        outln!("{l}");
    }
    outln!(
        "{:<18} {:<10} {:>9} {:>7} {:>7} {:>7} {:>7} {:>7} {:>7} {:>8} {:>7} {:>7} {:>7}",
        "controller",
        "outcome",
        "clear m",
        "P>1-α",
        "R>0",
        "max P",
        "collide",
        "goal s",
        "rmse m",
        "effort",
        "relaxed",
        "p50 µs",
        "p99 µs"
    );
    let opt = |v: Option<f64>, digits: usize| match v {
        Some(v) => format!("{v:.digits$}"),
        None => "-".to_owned(),
    };
    for e in s {
        outln!(
            "{:<18} {:<10} {:>9.4} {:>7} {:>7} {:>7.4} {:>7} {:>7} {:>7} {:>8.3} {:>7} {:>7.1} {:>7.1}",
            e.controller,
            e.outcome.as_str(),
            e.min_clearance_m,
            e.steps_violating,
            e.risk_positive_steps,
            e.max_p_violation,
            e.collision_steps,
            opt(e.time_to_goal_secs, 2),
            opt(e.tracking_rmse_m, 3),
            e.control_effort,
            e.relaxed_steps,
            e.latency_p50_us,
            e.latency_p99_us
        );
    }
    for (e, kind) in s.iter().zip(kinds) {
        outln!("{}", premise_line(scn, *kind, e));
        if let Some(first) = &e.first_theorem_violation {
            let _ = writeln!(
                std::io::stderr(),
                "THEOREM CHECK FAILED for {}: {} violations, first at {first}",
                e.controller,
                e.theorem_violations
            );
        }
    }
    for e in s {
        if let Some(line) = path_line(e) {
            outln!("{line}");
        }
    }
    Ok(())
}

/// The theorem check of one controller: among obstacle-steps where the
/// guarantee's premise held (W1 to the samples ≤ ε, no mass outside the support,
/// R ≤ 0), none may have P_true > 1 − α. A filter without a risk layer, or a
/// measure without an ambiguity set, has no premise: said so instead.
fn premise_line(scn: &Scenario, kind: FilterKind, e: &EpisodeSummary) -> String {
    if !has_risk(kind) {
        return format!(
            "{:<18} no premise: no risk layer, so nothing is promised about P_true",
            e.controller
        );
    }
    let m = scn.filter.measure;
    if let Some(b) = &e.baseline {
        return baseline_line(&e.controller, b);
    }
    if !has_premise(m) {
        return format!(
            "{:<18} no premise: `{}` has no ambiguity set, so R ≤ 0 bounds the samples, not the world's law (filter.measure = wasserstein-ball has one)",
            e.controller,
            m.as_str()
        );
    }
    let cvar = if e.cvar_checked_steps > 0 {
        format!(
            " · CVaR check on {} held steps: the world's CVaR above R {} times, R − CVaR mean {:.4} min {:.4}",
            e.cvar_checked_steps, e.cvar_check_violations, e.mean_cvar_slack, e.min_cvar_slack
        )
    } else {
        String::new()
    };
    let undecided = if e.premise_undecided > 0 {
        format!(
            " ({} undecided: the planar W1 bounds straddle ε)",
            e.premise_undecided
        )
    } else {
        String::new()
    };
    let w1 = match e.mean_w1_bounds {
        Some([lo, hi]) if !e.mean_w1_to_samples.is_finite() => {
            format!("W1 to samples (planar, bounds) mean [{lo:.4}, {hi:.4}]")
        }
        _ => format!(
            "W1 to samples mean {:.4} max {:.4}",
            e.mean_w1_to_samples, e.max_w1_to_samples
        ),
    };
    let closest = e.max_p_premise_held.map_or(String::new(), |p| {
        format!(
            " (max P_true where it held {p:.4}, promise ≤ {:.4})",
            1.0 - e.alpha
        )
    });
    format!(
        "{:<18} premise held on {} of {} obstacle-steps{undecided} · theorem violations {}{closest} · P_true > 1 − α outside the premise {} · {w1}{cvar}",
        e.controller,
        e.premise_held,
        e.premise_held + e.premise_failed + e.premise_undecided,
        e.theorem_violations,
        e.violations_outside_premise,
    )
}

/// A baseline's own premise and promise (`drcbf_core::metrics::baselines`): the
/// exact-moment row for the moment forms, the coverage count for the order
/// statistics.
fn baseline_line(who: &str, b: &drcbf_core::metrics::baselines::BaselineCheck) -> String {
    let states = |premise: &str| {
        format!(
            "premise ({premise}) held on {} of {} obstacle-steps, {} undecided",
            b.held,
            b.held + b.failed + b.undecided,
            b.undecided
        )
    };
    let certified = format!(
        "R ≤ 0 on {} of them, P_true > 1 − α on {}",
        b.certified, b.certified_exceed
    );
    match b.measure.as_str() {
        "gaussian" | "moment" => {
            let premise = if b.measure == "gaussian" {
                "the world's h is Gaussian"
            } else {
                "the world's h has a finite variance"
            };
            format!(
                "{who:<18} {} · {certified} · with the world's exact moments: {} steps with ρ ≤ 0, P_true > 1 − α on {} (must be 0) · the sample moments were optimistic on {} steps",
                states(premise),
                b.exact_rows, b.exact_row_violations, b.optimistic_steps
            )
        }
        _ => {
            let what = if b.measure == "conformal" {
                "Σ P(new draw > R)"
            } else {
                "R below the world's VaR"
            };
            let theorem = if b.measure == "sample-var" {
                format!(" · theorem violations {} (must be 0)", b.theorem_violations)
            } else {
                String::new()
            };
            format!(
                "{who:<18} {} · {certified} · coverage: {what} {:.2} on {} steps, promised {:.2}, limit {:.2} at 1 − 1e-3: {}{theorem}",
                states("the step's samples are i.i.d. draws of the world's law"),
                b.misses,
                b.coverage_steps,
                b.promised_misses,
                b.miss_limit(),
                if b.coverage_steps == 0 {
                    "not checked"
                } else if b.coverage_violated() {
                    "EXCEEDED"
                } else {
                    "within"
                }
            )
        }
    }
}

/// Path following against the reference circle (tracking scenarios).
fn path_line(e: &EpisodeSummary) -> Option<String> {
    let p = e.path.as_ref()?;
    let fmt = |v: &[f64]| {
        v.iter()
            .map(|d| format!("{d:.3}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    Some(format!(
        "{:<18} path: cross-track RMSE {:.4} m (away from obstacles {:.4} m) · the path just clearing each barrier: {:.4} m per lap, {:.4} m with this filter's margin (radii {}) · laps {:.2} · deviation at obstacles [{}] m · stuck {} time(s), {:.2} s",
        e.controller,
        p.cross_track_rmse_m,
        p.cross_track_rmse_away_m,
        p.clearing_path_rmse_m,
        p.clearing_path_dr_rmse_m,
        fmt(&p.effective_radius_m),
        p.laps,
        fmt(&p.obstacle_deviation_m),
        p.stuck_events.len(),
        p.stuck_secs
    ))
}
