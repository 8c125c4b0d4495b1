//! The statistics of a report: [`Estimate`] (a mean or share with its 95%
//! interval) and the per-cell aggregates [`CellStats`] of the episode records.

use std::collections::BTreeMap;

use serde::Serialize;

use drcbf_core::batch::EpisodeRecord;
use drcbf_core::filter::FilterKind;
use drcbf_core::outcome::Outcome;
use drcbf_core::scenario::MeasureName;

/// Mean with a 95% interval.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Estimate {
    /// Mean.
    pub mean: f64,
    /// Lower end.
    pub lo: f64,
    /// Upper end.
    pub hi: f64,
    /// Number of values.
    pub n: usize,
}

impl Estimate {
    /// Mean ± 1.96 standard errors of finite values.
    pub fn of(values: impl IntoIterator<Item = f64>) -> Self {
        let v: Vec<f64> = values.into_iter().filter(|x| x.is_finite()).collect();
        let n = v.len();
        if n == 0 {
            return Self {
                mean: f64::NAN,
                lo: f64::NAN,
                hi: f64::NAN,
                n,
            };
        }
        let mean = v.iter().sum::<f64>() / n as f64;
        let var = if n > 1 {
            v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64
        } else {
            0.0
        };
        let half = 1.96 * (var / n as f64).sqrt();
        Self {
            mean,
            lo: mean - half,
            hi: mean + half,
            n,
        }
    }

    /// Wilson score interval of `k` successes in `n`.
    pub fn proportion(k: usize, n: usize) -> Self {
        if n == 0 {
            return Self {
                mean: f64::NAN,
                lo: f64::NAN,
                hi: f64::NAN,
                n,
            };
        }
        let z = 1.96f64;
        let p = k as f64 / n as f64;
        let nn = n as f64;
        let den = 1.0 + z * z / nn;
        let c = (p + z * z / (2.0 * nn)) / den;
        let h = z * (p * (1.0 - p) / nn + z * z / (4.0 * nn * nn)).sqrt() / den;
        Self {
            mean: p,
            lo: (c - h).max(0.0),
            hi: (c + h).min(1.0),
            n,
        }
    }

    /// The table cell: the mean, and its interval when over several values.
    pub(super) fn cell(&self, digits: usize) -> String {
        if !self.mean.is_finite() {
            return "–".into();
        }
        if self.n > 1 {
            format!(
                "{:.*} [{:.*}, {:.*}]",
                digits, self.mean, digits, self.lo, digits, self.hi
            )
        } else {
            format!("{:.*}", digits, self.mean)
        }
    }
}

/// Aggregates of one cell.
#[derive(Debug, Clone, Serialize)]
pub struct CellStats {
    /// Scenario.
    pub scenario: String,
    /// Filter.
    pub filter: FilterKind,
    /// Measure (`-`: the filter has no risk layer).
    #[serde(serialize_with = "drcbf_core::batch::measure_or_dash::serialize")]
    pub measure: Option<MeasureName>,
    /// α.
    pub alpha: f64,
    /// ε.
    pub epsilon: f64,
    /// N_s.
    pub n_samples: usize,
    /// Shift label.
    pub shift: String,
    /// Its kind (`none`, `mean`, `cvar-worst`, …).
    pub shift_kind: String,
    /// Where the controller's samples came from (`nominal`, `world`, `window`).
    pub samples: String,
    /// The `[mismatch]` level ([`drcbf_core::batch::mismatch_label`]; `none`: the scenario's own).
    pub mismatch: String,
    /// W1 of the shift.
    pub shift_w1: f64,
    /// Episodes.
    pub episodes: usize,
    /// Distinct trajectories among the cell's completed episodes (by
    /// fingerprint); the intervals below are over these only, one per trajectory.
    pub distinct_trajectories: usize,
    /// The trajectory fingerprints of the completed episodes, so that a summary
    /// over several cells (e.g. every shift at one ε) can count distinct
    /// trajectories across them.
    pub fingerprints: Vec<u64>,
    /// Worst episode: the largest max-over-steps P_true.
    pub worst_max_p_violation: f64,
    /// Worst episode: the smallest minimum clearance \[m\].
    pub worst_min_clearance_m: f64,
    /// Failed episodes (non-finite state, setup errors).
    pub failed: usize,
    /// Share of episodes with P_true ≤ 1 − α at every step.
    pub kept_every_step: Estimate,
    /// Share of successful episodes.
    pub success: Estimate,
    /// Share of episodes with a MuJoCo collision.
    pub collision: Estimate,
    /// Max-over-steps violation probability.
    pub max_p_violation: Estimate,
    /// Mean-over-steps violation probability.
    pub mean_p_violation: Estimate,
    /// Fraction of steps above 1 − α.
    pub frac_steps_above: Estimate,
    /// Minimum clearance \[m\].
    pub min_clearance_m: Estimate,
    /// Time to goal \[s\] (successful episodes).
    pub time_to_goal_secs: Estimate,
    /// Tracking RMSE \[m\].
    pub tracking_rmse_m: Estimate,
    /// Path length \[m\].
    pub path_length_m: Estimate,
    /// Control effort.
    pub control_effort: Estimate,
    /// Relaxed-QP steps, total.
    pub relaxed_steps: u64,
    /// Fallback steps, total.
    pub fallback_steps: u64,
    /// Share of obstacle-steps where the guarantee's premise held (W1 from the
    /// world's law to the controller's samples ≤ ε, no mass outside the support,
    /// R ≤ 0), over all episodes of the cell.
    pub premise_held_share: f64,
    /// Obstacle-steps with the premise held and P_true > 1 − α, total: the theorem
    /// says 0; anything else is a defect.
    pub theorem_violations: usize,
    /// Obstacle-steps with the premise failed and P_true > 1 − α, total.
    pub violations_outside_premise: usize,
    /// Obstacle-steps with the premise held, total.
    pub premise_held: usize,
    /// Obstacle-steps, total (held + failed + undecided).
    pub obstacle_steps: usize,
    /// Obstacle-steps whose premise could not be decided (planar noise), total.
    pub premise_undecided: usize,
    /// Obstacle-steps with the premise on the support held, total.
    pub premise_on_support_held: usize,
    /// Of those, P_true > 1 − α + P(w ∉ support), total (must be 0).
    pub support_bound_violations: usize,
    /// Obstacle-steps against realised MuJoCo geometry, total.
    pub realised_steps: usize,
    /// Physical violations among them, total.
    pub realised_violations: usize,
    /// Their expected number, `Σ P_true`.
    pub realised_expected: f64,
    /// The variance of that count, `Σ P_true(1 − P_true)`.
    pub realised_variance: f64,
    /// Steps with the filter's own R > 0, total.
    pub risk_positive_steps: usize,
    /// Mean over episodes of the mean W1 from the world's law to the samples.
    pub w1_to_samples: Estimate,
    /// Obstacle-steps of the CVaR check, total.
    pub cvar_checked_steps: usize,
    /// Of those, the world's CVaR above R (must be 0), total.
    pub cvar_check_violations: usize,
    /// Mean `R − CVaR_world` over the checked steps of the cell: the conservatism
    /// the ball paid (NaN without checked steps).
    pub mean_cvar_slack: f64,
    /// The smallest `R − CVaR_world` over them.
    pub min_cvar_slack: f64,
    /// Largest `P_true` over the steps where the premise held, over the cell's
    /// episodes: how close the world came to the promise `1 − α` (`None`: never held).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_p_premise_held: Option<f64>,
    /// A baseline measure's own check, summed over the cell's episodes, with its
    /// coverage limit (`None` for every other measure).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub baseline: Option<CellBaseline>,
    /// Filter latency p50 \[µs\], median over episodes.
    pub latency_p50_us: f64,
    /// Filter latency p99 \[µs\], median over episodes.
    pub latency_p99_us: f64,
}

/// A baseline's check over a cell: the summed counts, the most misses its
/// promise allows at confidence 1 − 1e-3 over the cell's independent draws, and
/// whether they exceeded it.
#[derive(Debug, Clone, Serialize)]
pub struct CellBaseline {
    /// The summed check.
    #[serde(flatten)]
    pub check: drcbf_core::metrics::baselines::BaselineCheck,
    /// [`BaselineCheck::miss_limit`](drcbf_core::metrics::baselines::BaselineCheck::miss_limit).
    #[serde(serialize_with = "crate::report::cells::nan_as_null")]
    pub miss_limit: f64,
    /// Misses above the limit.
    pub coverage_violated: bool,
}

/// NaN as JSON `null` (serde_json writes NaN as null already; explicit here).
pub(crate) fn nan_as_null<S: serde::Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
    if v.is_finite() {
        s.serialize_f64(*v)
    } else {
        s.serialize_none()
    }
}

fn cell_baseline(ok: &[&EpisodeRecord]) -> Option<CellBaseline> {
    let mut sum: Option<drcbf_core::metrics::baselines::BaselineCheck> = None;
    for r in ok {
        if let Some(b) = &r.metrics.baseline {
            match sum.as_mut() {
                Some(s) => s.merge(b),
                None => sum = Some(b.clone()),
            }
        }
    }
    sum.map(|check| CellBaseline {
        miss_limit: check.miss_limit(),
        coverage_violated: check.coverage_violated(),
        check,
    })
}

fn median(v: Vec<f64>) -> f64 {
    drcbf_core::stats::quantile_of_finite(v, 0.5)
}

/// Groups records by cell, in cell order.
pub fn aggregate(records: &[EpisodeRecord]) -> Vec<CellStats> {
    let mut cells: BTreeMap<String, Vec<&EpisodeRecord>> = BTreeMap::new();
    for r in records {
        cells.entry(r.cell.clone()).or_default().push(r);
    }
    cells.values().map(|rs| cell_stats(rs)).collect()
}

/// One episode per distinct trajectory: re-scoring the same path under another
/// shift is not an independent trial. Records without a fingerprint (written
/// before it existed) count as distinct.
fn distinct<'a>(all_ok: &[&&'a EpisodeRecord]) -> Vec<&'a EpisodeRecord> {
    let mut seen = std::collections::HashSet::new();
    all_ok
        .iter()
        .map(|r| **r)
        .filter(|r| {
            let f = r.metrics.trajectory_fingerprint;
            f == 0 || seen.insert(f)
        })
        .collect()
}

/// The share of obstacle-steps whose premise held (NaN with none).
fn premise_held_share(ok: &[&EpisodeRecord]) -> f64 {
    let held: usize = ok.iter().map(|r| r.metrics.premise_held).sum();
    let all: usize = ok
        .iter()
        .map(|r| r.metrics.premise_held + r.metrics.premise_failed + r.metrics.premise_undecided)
        .sum();
    if all > 0 {
        held as f64 / all as f64
    } else {
        f64::NAN
    }
}

/// R − CVaR_world averaged over every CVaR-checked step of the cell (NaN with none).
fn mean_cvar_slack(ok: &[&EpisodeRecord]) -> f64 {
    let (mut sum, mut n) = (0.0, 0usize);
    for r in ok.iter().filter(|r| r.metrics.cvar_checked_steps > 0) {
        sum += r.metrics.mean_cvar_slack * r.metrics.cvar_checked_steps as f64;
        n += r.metrics.cvar_checked_steps;
    }
    if n > 0 {
        sum / n as f64
    } else {
        f64::NAN
    }
}

/// The statistics of one cell's records (`rs` is not empty).
fn cell_stats(rs: &[&EpisodeRecord]) -> CellStats {
    let j = &rs[0].job;
    let all_ok: Vec<&&EpisodeRecord> = rs
        .iter()
        .filter(|r| r.metrics.outcome != Outcome::Failed)
        .collect();
    let ok = distinct(&all_ok);
    let n = ok.len();
    let thr = 1.0 - j.alpha;
    let kept = ok
        .iter()
        .filter(|r| r.metrics.max_p_violation <= thr)
        .count();
    let succ = ok.iter().filter(|r| r.metrics.success).count();
    let coll = ok.iter().filter(|r| r.metrics.collision_steps > 0).count();
    let m = |f: &dyn Fn(&EpisodeRecord) -> f64| Estimate::of(ok.iter().map(|r| f(r)));
    CellStats {
        scenario: j.scenario.clone(),
        filter: j.filter,
        measure: j.measure,
        alpha: j.alpha,
        epsilon: j.epsilon,
        n_samples: j.n_samples,
        shift: j.shift.label(),
        shift_kind: j.shift.kind_name().to_owned(),
        samples: j.samples.as_str().to_owned(),
        mismatch: drcbf_core::batch::mismatch_label(&j.mismatch),
        shift_w1: rs
            .iter()
            .map(|r| r.shift_w1)
            .find(|w| w.is_finite())
            .unwrap_or(f64::NAN),
        episodes: rs.len(),
        failed: rs.len() - all_ok.len(),
        distinct_trajectories: n,
        fingerprints: all_ok
            .iter()
            .map(|r| r.metrics.trajectory_fingerprint)
            .collect(),
        worst_max_p_violation: all_ok
            .iter()
            .map(|r| r.metrics.max_p_violation)
            .fold(f64::NAN, f64::max),
        worst_min_clearance_m: all_ok
            .iter()
            .map(|r| r.metrics.min_clearance_m)
            .fold(f64::NAN, f64::min),
        kept_every_step: Estimate::proportion(kept, n),
        success: Estimate::proportion(succ, n),
        collision: Estimate::proportion(coll, n),
        max_p_violation: m(&|r| r.metrics.max_p_violation),
        mean_p_violation: m(&|r| r.metrics.mean_p_violation),
        frac_steps_above: m(&|r| r.metrics.frac_steps_above),
        min_clearance_m: m(&|r| r.metrics.min_clearance_m),
        time_to_goal_secs: m(&|r| r.metrics.time_to_goal_secs.unwrap_or(f64::NAN)),
        tracking_rmse_m: m(&|r| r.metrics.tracking_rmse_m.unwrap_or(f64::NAN)),
        path_length_m: m(&|r| r.metrics.path_length_m),
        control_effort: m(&|r| r.metrics.control_effort),
        relaxed_steps: ok.iter().map(|r| r.metrics.relaxed_steps).sum(),
        fallback_steps: ok.iter().map(|r| r.metrics.fallback_steps).sum(),
        premise_held_share: premise_held_share(&ok),
        theorem_violations: ok.iter().map(|r| r.metrics.theorem_violations).sum(),
        premise_held: ok.iter().map(|r| r.metrics.premise_held).sum(),
        obstacle_steps: ok
            .iter()
            .map(|r| {
                r.metrics.premise_held + r.metrics.premise_failed + r.metrics.premise_undecided
            })
            .sum(),
        premise_undecided: ok.iter().map(|r| r.metrics.premise_undecided).sum(),
        premise_on_support_held: ok.iter().map(|r| r.metrics.premise_on_support_held).sum(),
        support_bound_violations: ok.iter().map(|r| r.metrics.support_bound_violations).sum(),
        realised_steps: ok.iter().map(|r| r.metrics.realised_steps).sum(),
        realised_violations: ok.iter().map(|r| r.metrics.realised_violations).sum(),
        realised_expected: ok.iter().map(|r| r.metrics.realised_expected).sum(),
        realised_variance: ok.iter().map(|r| r.metrics.realised_variance).sum(),
        risk_positive_steps: ok.iter().map(|r| r.metrics.risk_positive_steps).sum(),
        violations_outside_premise: ok
            .iter()
            .map(|r| r.metrics.violations_outside_premise)
            .sum(),
        w1_to_samples: m(&|r| r.metrics.mean_w1_to_samples.unwrap_or(f64::NAN)),
        cvar_checked_steps: ok.iter().map(|r| r.metrics.cvar_checked_steps).sum(),
        cvar_check_violations: ok.iter().map(|r| r.metrics.cvar_check_violations).sum(),
        mean_cvar_slack: mean_cvar_slack(&ok),
        min_cvar_slack: ok
            .iter()
            .filter(|r| r.metrics.cvar_checked_steps > 0)
            .map(|r| r.metrics.min_cvar_slack)
            .fold(f64::NAN, f64::min),
        max_p_premise_held: ok
            .iter()
            .filter_map(|r| r.metrics.max_p_premise_held)
            .reduce(f64::max),
        baseline: cell_baseline(&ok),
        latency_p50_us: median(ok.iter().map(|r| r.timing.latency_p50_us).collect()),
        latency_p99_us: median(ok.iter().map(|r| r.timing.latency_p99_us).collect()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wilson_interval_contains_the_share() {
        let e = Estimate::proportion(95, 100);
        assert!(
            e.lo < 0.95 && e.hi > 0.95 && e.lo > 0.88 && e.hi < 0.98,
            "{e:?}"
        );
        let e = Estimate::proportion(0, 10);
        assert_eq!(e.lo, 0.0);
        assert!(e.hi > 0.2 && e.hi < 0.35);
    }

    #[test]
    fn mean_interval_shrinks_with_n() {
        let a = Estimate::of((0..10).map(|i| i as f64));
        let b = Estimate::of((0..1000).map(|i| (i % 10) as f64));
        assert!((a.mean - 4.5).abs() < 1e-12 && (b.mean - 4.5).abs() < 1e-12);
        assert!(b.hi - b.lo < a.hi - a.lo);
    }
}
