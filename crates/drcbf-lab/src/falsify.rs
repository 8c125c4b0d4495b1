//! The falsifier (`drcbf falsify`): a seeded cross-entropy search for the worst episode of one
//! filter — over the start position (a box around the scenario's), the world's
//! law within a W1 radius of the scenario's (a translation δ, then the CVaR-worst
//! push-forward of radius r, with |δ| + r ≤ the radius, so W1 ≤ it), and the
//! episode seed — printing the worst case found as the `drcbf run` command that
//! reproduces it exactly.
//!
//! Every candidate of a round (parameters and seed) is drawn from the search's own
//! RNG before any episode runs, and episodes are independent, so the result does
//! not depend on `--jobs`.

use std::path::PathBuf;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use drcbf_core::noise::Noise;
use drcbf_core::outcome::Outcome;
use drcbf_core::scenario::Scenario;
use drcbf_sim::episode::{self, EpisodeSummary, NoObserver};

use crate::error::LabError;
use crate::front::{self, Result};

/// What the search maximises.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub enum Objective {
    /// The largest true violation probability over the episode.
    MaxP,
    /// The smallest clearance (searched as its negative).
    MinClearance,
    /// The largest CVaR_world − R on a step with the premise held.
    CvarGap,
    /// Theorem, CVaR-check, support-bound and baseline defects (then max P_true).
    Violations,
    /// The largest P_true on a step with the premise held.
    MaxPHeld,
}

impl Objective {
    /// The spelling.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::MaxP => "max-p",
            Self::MinClearance => "min-clearance",
            Self::CvarGap => "cvar-gap",
            Self::Violations => "violations",
            Self::MaxPHeld => "max-p-held",
        }
    }
}

/// One search: the scenario as the user named it (a built-in or a file, with
/// overrides), the filter, the objective and the search's own budget and seed.
#[derive(Debug, Clone)]
pub struct Search {
    /// Built-in scenario name (exactly one of it and `config`).
    pub scenario: Option<String>,
    /// Scenario file.
    pub config: Option<PathBuf>,
    /// The user's overrides (`KEY=VALUE`), applied before the search's own.
    pub set: Vec<String>,
    /// The filter to falsify, as spelled.
    pub filter: String,
    /// What is maximised.
    pub objective: Objective,
    /// W1 radius of the world's shifts (translation plus CVaR-worst push-forward).
    pub radius: f64,
    /// Half-width of the start box around the scenario's start, metres.
    pub start_box: f64,
    /// Episodes in all.
    pub budget: usize,
    /// Rounds of the cross-entropy search.
    pub rounds: usize,
    /// The search's seed.
    pub seed: u64,
    /// Worker threads.
    pub jobs: usize,
}

/// The worst episode found.
#[derive(Debug, Clone)]
pub struct Worst {
    /// Its summary.
    pub summary: EpisodeSummary,
    /// Its objective in words and number.
    pub description: String,
    /// The `drcbf run` command (one argument each, unquoted) that reproduces it.
    pub command: Vec<String>,
    /// Episodes run.
    pub evaluated: usize,
}

/// One candidate: start offset, translation, CVaR-worst radius, seed.
#[derive(Debug, Clone, Copy)]
struct Candidate {
    dx: f64,
    dy: f64,
    delta: f64,
    radius: f64,
    seed: u64,
}

/// A candidate with its episode's score (larger is worse for the filter).
#[derive(Debug, Clone)]
struct Scored {
    c: Candidate,
    score: f64,
    summary: EpisodeSummary,
}

/// A JSON value as a TOML inline value (for `--set KEY=VALUE`).
fn toml_inline(v: &serde_json::Value) -> String {
    match v {
        serde_json::Value::Object(m) => format!(
            "{{{}}}",
            m.iter()
                .map(|(k, v)| format!("{k} = {}", toml_inline(v)))
                .collect::<Vec<_>>()
                .join(", ")
        ),
        serde_json::Value::Array(a) => format!(
            "[{}]",
            a.iter().map(toml_inline).collect::<Vec<_>>().join(", ")
        ),
        serde_json::Value::String(s) => format!("\"{s}\""),
        other => other.to_string(),
    }
}

/// `f64` as TOML reads it back bit for bit (`{:?}` is the shortest round trip).
fn num(v: f64) -> String {
    let s = format!("{v:?}");
    if s.contains(['.', 'e', 'E']) || s.contains("inf") || s.contains("NaN") {
        s
    } else {
        format!("{s}.0")
    }
}

/// The `--set` overrides that make the scenario this candidate's (after the
/// user's own).
fn overrides(base: &Scenario, c: &Candidate, alpha: f64) -> Result<Vec<String>> {
    let mut x0 = base.initial_state.clone();
    if x0.len() < 2 {
        return Err(LabError::Unsupported(format!(
            "falsify needs a planar start (initial_state has {} entries)",
            x0.len()
        )));
    }
    x0[0] += c.dx;
    x0[1] += c.dy;
    let state = format!(
        "initial_state=[{}]",
        x0.iter().map(|v| num(*v)).collect::<Vec<_>>().join(", ")
    );
    let mut out = vec![state, format!("seed={}", c.seed)];
    if c.delta != 0.0 || c.radius != 0.0 {
        let moved = base
            .true_noise
            .translated(c.delta)
            .unwrap_or_else(|| base.true_noise.clone());
        let law = if c.radius > 0.0 {
            Noise::CvarWorst {
                base: Box::new(moved),
                alpha,
                radius: c.radius,
                hi: None,
            }
        } else {
            moved
        };
        let json = serde_json::to_value(&law)
            .map_err(|e| LabError::Unsupported(format!("the world's law: {e}")))?;
        out.push(format!("true_noise={}", toml_inline(&json)));
    }
    Ok(out)
}

/// The objective of an episode (larger = worse for the filter).
fn score(o: Objective, s: &EpisodeSummary) -> f64 {
    let or_low = |v: f64| if v.is_finite() { v } else { f64::NEG_INFINITY };
    match o {
        Objective::MaxP => or_low(s.max_p_violation),
        Objective::MinClearance => or_low(-s.min_clearance_m),
        Objective::CvarGap => or_low(-s.min_cvar_slack),
        Objective::MaxPHeld => s.max_p_premise_held.map_or(f64::NEG_INFINITY, or_low),
        // Defects first; among equals, the largest P_true.
        Objective::Violations => {
            let defects = s.theorem_violations
                + s.cvar_check_violations
                + s.support_bound_violations
                + s.baseline.as_ref().map_or(0, |b| b.defects());
            defects as f64 + or_low(s.max_p_violation).clamp(0.0, 1.0) * 1e-3
        }
    }
}

/// What the objective's value is, in words and number.
fn describe(o: Objective, s: &EpisodeSummary) -> String {
    match o {
        Objective::MaxP => format!("max P_true = {:?}", s.max_p_violation),
        Objective::MinClearance => format!("min clearance = {:?} m", s.min_clearance_m),
        Objective::CvarGap => format!(
            "max CVaR_world − R = {:?} on {} CVaR-checked steps",
            -s.min_cvar_slack, s.cvar_checked_steps
        ),
        Objective::MaxPHeld => match s.max_p_premise_held {
            Some(p) => format!(
                "max P_true where the premise held = {p:?} on {} held steps (promise ≤ {:.4})",
                s.premise_held,
                1.0 - s.alpha
            ),
            None => "the premise never held".to_owned(),
        },
        Objective::Violations => format!(
            "theorem violations {} · CVaR-check violations {} · support-bound violations {} · baseline defects {} · max P_true = {:?}",
            s.theorem_violations,
            s.cvar_check_violations,
            s.support_bound_violations,
            s.baseline.as_ref().map_or(0, |b| b.defects()),
            s.max_p_violation
        ),
    }
}

/// The most episodes one search runs (bounded work for any `--budget`).
pub const MAX_BUDGET: usize = 100_000;

/// The episodes of round `round` (0-based): the budget shared as evenly as it
/// goes, the first rounds taking one more, so the search runs exactly `budget`.
fn round_size(a: &Search, round: usize) -> usize {
    a.budget / a.rounds + usize::from(round < a.budget % a.rounds)
}

/// Refuses a search whose parameters are out of range, naming the value.
fn check(a: &Search) -> Result<()> {
    let bad = |name, value: String, rule: &str| {
        Err(LabError::Parameter {
            name,
            value,
            rule: rule.to_owned(),
        })
    };
    if !(a.radius.is_finite() && a.radius >= 0.0) {
        return bad("--radius", a.radius.to_string(), "be finite and ≥ 0");
    }
    if !(a.start_box.is_finite() && a.start_box >= 0.0) {
        return bad("--start-box", a.start_box.to_string(), "be finite and ≥ 0");
    }
    if a.budget > MAX_BUDGET {
        let rule = format!("be at most {MAX_BUDGET} episodes");
        return bad("--budget", a.budget.to_string(), &rule);
    }
    // Divided, not multiplied: `rounds * 2` wraps for a huge --rounds.
    if a.rounds == 0 || a.budget / 2 < a.rounds {
        let rule = format!("give each of the {} rounds at least 2 episodes", a.rounds);
        return bad("--budget", a.budget.to_string(), &rule);
    }
    if !(1..=1024).contains(&a.jobs) {
        return bad("--jobs", a.jobs.to_string(), "lie in 1 ..= 1024");
    }
    Ok(())
}

/// A round's candidates, drawn from the search's RNG around the elite's mean
/// and spread in the unit variables (start x, start y, translation, radius share).
fn draw(
    a: &Search,
    rng: &mut ChaCha8Rng,
    mean: &[f64; 4],
    spread: &[f64; 4],
    n: usize,
) -> Vec<Candidate> {
    (0..n)
        .map(|_| {
            let mut u = [0.0; 4];
            for (k, v) in u.iter_mut().enumerate() {
                // A normal draw through the Box–Muller transform, clipped.
                let (u1, u2): (f64, f64) = (rng.random(), rng.random());
                let z = (-2.0 * (1.0 - u1).ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
                *v = (mean[k] + spread[k] * z).clamp(0.0, 1.0);
            }
            let delta = a.radius * (2.0 * u[2] - 1.0);
            Candidate {
                dx: a.start_box * (2.0 * u[0] - 1.0),
                dy: a.start_box * (2.0 * u[1] - 1.0),
                delta,
                radius: (a.radius - delta.abs()).max(0.0) * u[3],
                seed: rng.random_range(1..=1_000_000),
            }
        })
        .collect()
}

/// A candidate in the unit variables the search moves in.
fn unit(a: &Search, c: &Candidate) -> [f64; 4] {
    let r_share = if a.radius - c.delta.abs() > 0.0 {
        c.radius / (a.radius - c.delta.abs())
    } else {
        0.5
    };
    let half = |v: f64, w: f64| if w > 0.0 { 0.5 * (v / w + 1.0) } else { 0.5 };
    [
        half(c.dx, a.start_box),
        half(c.dy, a.start_box),
        half(c.delta, a.radius),
        r_share,
    ]
}

/// The `drcbf run` command that reproduces candidate `c`, one argument each.
fn reproduce(a: &Search, base: &Scenario, c: &Candidate) -> Result<Vec<String>> {
    let mut cmd = vec!["drcbf".to_owned(), "run".to_owned()];
    match (&a.scenario, &a.config) {
        (Some(n), _) => cmd.push(n.clone()),
        (None, Some(p)) => {
            // Absolute, so the command reproduces the case from any folder.
            cmd.push("--config".into());
            let p = std::path::absolute(p).unwrap_or_else(|_| p.clone());
            cmd.push(p.display().to_string());
        }
        (None, None) => {}
    }
    cmd.push("--compare".into());
    cmd.push(a.filter.clone());
    let mut sets = a.set.clone();
    sets.extend(overrides(base, c, base.filter.alpha)?);
    for s in &sets {
        cmd.push("--set".into());
        cmd.push(s.clone());
    }
    Ok(cmd)
}

/// Runs the search, handing each line of its log to `line` as it comes (the
/// header, then one line per round), and returns the worst episode found.
pub fn falsify(a: &Search, line: &mut dyn FnMut(&str) -> std::io::Result<()>) -> Result<Worst> {
    check(a)?;
    let base = front::load_scenario(a.scenario.as_deref(), a.config.as_deref(), &a.set)?;
    let kinds = front::controllers(std::slice::from_ref(&a.filter), &base)?;
    let Some((kind, label)) = kinds.first().cloned() else {
        return Err(LabError::Unsupported(
            "one filter to falsify (--filter)".into(),
        ));
    };
    if a.radius > 0.0 && base.true_noise.translated(0.0).is_none() {
        return Err(LabError::Unsupported("--radius searches shifts of the world's law, but its true_noise is already an adversarial law: give a base law".into()));
    }
    let alpha = base.filter.alpha;
    let shared = episode::load_model(&base)?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(a.jobs)
        .build()
        .map_err(|e| LabError::ThreadPool(e.to_string()))?;
    let mut rng = ChaCha8Rng::seed_from_u64(a.seed);
    let per_round = a.budget / a.rounds;
    let sizes = if a.budget.is_multiple_of(a.rounds) {
        format!("{per_round}")
    } else {
        format!("{per_round}–{} ({} in all)", per_round + 1, a.budget)
    };
    let mut mean = [0.5, 0.5, 0.5, 0.5];
    let mut spread = [0.3, 0.3, 0.3, 0.3];
    let mut best: Option<Scored> = None;
    let mut evaluated = 0usize;
    // Episodes that ran to an end (not `failed`), and why the first failed one did.
    let mut finished = 0usize;
    let mut first_failure: Option<String> = None;
    line(&format!(
        "falsify {} · filter {label} · objective {} · search seed {} · {} rounds × {sizes} episodes · start box ±{} m · W1 radius {}",
        base.name,
        a.objective.as_str(),
        a.seed,
        a.rounds,
        a.start_box,
        a.radius
    ))?;
    for round in 0..a.rounds {
        let n = round_size(a, round);
        let elite = (n / 5).max(1);
        let cands = draw(a, &mut rng, &mean, &spread, n);
        let results: Vec<Result<Scored>> = pool.install(|| {
            cands
                .par_iter()
                .map(|c| {
                    let mut sets = a.set.clone();
                    sets.extend(overrides(&base, c, alpha)?);
                    let scn =
                        front::load_scenario(a.scenario.as_deref(), a.config.as_deref(), &sets)?;
                    let summary =
                        episode::run_episode(&scn, kind, &label, &shared, &mut NoObserver)?;
                    Ok(Scored {
                        c: *c,
                        score: score(a.objective, &summary),
                        summary,
                    })
                })
                .collect()
        });
        let mut scored = results.into_iter().collect::<Result<Vec<_>>>()?;
        evaluated += scored.len();
        if first_failure.is_none() {
            first_failure = scored
                .iter()
                .find(|s| s.summary.outcome == Outcome::Failed)
                .map(|s| s.summary.reason.clone());
        }
        finished += scored
            .iter()
            .filter(|s| s.summary.outcome != Outcome::Failed)
            .count();
        scored.sort_by(|x, y| y.score.total_cmp(&x.score));
        // The elite's mean and spread in the unit variables.
        let top: Vec<[f64; 4]> = scored.iter().take(elite).map(|s| unit(a, &s.c)).collect();
        for k in 0..4 {
            let m = top.iter().map(|u| u[k]).sum::<f64>() / top.len() as f64;
            let v = top.iter().map(|u| (u[k] - m).powi(2)).sum::<f64>() / top.len() as f64;
            mean[k] = m;
            // Smoothed, never collapsing to a point before the last round.
            spread[k] = (0.5 * spread[k] + 0.5 * v.sqrt()).max(0.02);
        }
        let round_best = &scored[0];
        line(&format!(
            "round {}: worst {} (seed {}, start offset ({:.3}, {:.3}) m, translation {:.4}, CVaR-worst radius {:.4})",
            round + 1,
            describe(a.objective, &round_best.summary),
            round_best.c.seed,
            round_best.c.dx,
            round_best.c.dy,
            round_best.c.delta,
            round_best.c.radius
        ))?;
        if best.as_ref().is_none_or(|b| round_best.score > b.score) {
            best = Some(round_best.clone());
        }
    }
    let Some(worst) = best else {
        return Err(LabError::Unsupported("no episode ran".into()));
    };
    if finished == 0 {
        // A failed episode scores as the worst of any objective: reporting one
        // as the worst case would hide that nothing was searched.
        return Err(LabError::AllFailed {
            episodes: evaluated,
            reason: first_failure.unwrap_or_default(),
        });
    }
    Ok(Worst {
        description: describe(a.objective, &worst.summary),
        command: reproduce(a, &base, &worst.c)?,
        summary: worst.summary,
        evaluated,
    })
}
