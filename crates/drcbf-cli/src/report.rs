//! Reports of a batch: per-cell tables (markdown and JSON) with means and 95%
//! confidence intervals, and plots (PNG and SVG).
//!
//! Confidence intervals: `mean ± 1.96 s/√n` for continuous metrics, Wilson score
//! intervals for proportions.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use plotters::coord::Shift as PlotShift;
use plotters::prelude::*;
use serde::Serialize;

use drcbf_core::batch::{latest_by_key, read_results, BatchError, EpisodeRecord};
use drcbf_core::filter::FilterKind;
use drcbf_core::fsio::{write_atomic, AtomicFile};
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

    fn cell(&self, digits: usize) -> String {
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
    /// Where the controller's samples came from (`nominal`, `true`, `window`).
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
    /// Obstacle-steps, total (held + failed).
    pub obstacle_steps: usize,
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
    /// Filter latency p50 \[µs\], median over episodes.
    pub latency_p50_us: f64,
    /// Filter latency p99 \[µs\], median over episodes.
    pub latency_p99_us: f64,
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
    cells
        .values()
        .map(|rs| {
            let j = &rs[0].job;
            let all_ok: Vec<&&EpisodeRecord> = rs
                .iter()
                .filter(|r| r.metrics.outcome != Outcome::Failed)
                .collect();
            // One episode per distinct trajectory: re-scoring the same path under
            // another shift is not an independent trial. Records without a
            // fingerprint (written before it existed) count as distinct.
            let mut seen = std::collections::HashSet::new();
            let ok: Vec<&&EpisodeRecord> = all_ok
                .iter()
                .copied()
                .filter(|r| {
                    let f = r.metrics.trajectory_fingerprint;
                    f == 0 || seen.insert(f)
                })
                .collect();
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
                premise_held_share: {
                    let held: usize = ok.iter().map(|r| r.metrics.premise_held).sum();
                    let all: usize = ok
                        .iter()
                        .map(|r| r.metrics.premise_held + r.metrics.premise_failed)
                        .sum();
                    if all > 0 {
                        held as f64 / all as f64
                    } else {
                        f64::NAN
                    }
                },
                theorem_violations: ok.iter().map(|r| r.metrics.theorem_violations).sum(),
                premise_held: ok.iter().map(|r| r.metrics.premise_held).sum(),
                obstacle_steps: ok
                    .iter()
                    .map(|r| r.metrics.premise_held + r.metrics.premise_failed)
                    .sum(),
                premise_on_support_held: ok.iter().map(|r| r.metrics.premise_on_support_held).sum(),
                support_bound_violations: ok
                    .iter()
                    .map(|r| r.metrics.support_bound_violations)
                    .sum(),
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
                latency_p50_us: median(ok.iter().map(|r| r.timing.latency_p50_us).collect()),
                latency_p99_us: median(ok.iter().map(|r| r.timing.latency_p99_us).collect()),
            }
        })
        .collect()
}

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
            c.epsilon,
            c.n_samples,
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
            if c.premise_held_share.is_finite() {
                format!("{:.3}", c.premise_held_share)
            } else {
                "–".to_owned()
            },
            c.theorem_violations,
            c.violations_outside_premise,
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

const COLORS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
];

fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let _ = plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            include_bytes!("../assets/DejaVuSans.ttf"),
        );
    });
}

type PlotResult = Result<(), String>;

fn e2s<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
}

/// Draws one plot twice, to `<stem>.png` and `<stem>.svg`, each into a temporary
/// (named with the target's extension, which the encoder reads) renamed onto the
/// target when complete: a kill leaves the previous plot, never a truncated one.
macro_rules! render_both {
    ($dir:expr, $stem:expr, $size:expr, |$root:ident| $body:block) => {{
        (|| -> Result<Vec<PathBuf>, String> {
            let png = $dir.join(format!("{}.png", $stem));
            let svg = $dir.join(format!("{}.svg", $stem));
            {
                let f = AtomicFile::create(&png).map_err(e2s)?;
                {
                    let $root = BitMapBackend::new(f.temp_path(), $size).into_drawing_area();
                    let r: PlotResult = $body;
                    r?;
                }
                f.commit_external().map_err(e2s)?;
            }
            {
                let f = AtomicFile::create(&svg).map_err(e2s)?;
                {
                    let $root = SVGBackend::new(f.temp_path(), $size).into_drawing_area();
                    let r: PlotResult = $body;
                    r?;
                }
                f.commit_external().map_err(e2s)?;
            }
            Ok(vec![png, svg])
        })()
    }};
}

fn draw_trajectories<DB: DrawingBackend>(
    root: &DrawingArea<DB, PlotShift>,
    title: &str,
    obstacles: &[([f64; 2], f64)],
    band: f64,
    grow: f64,
    series: &[(String, Vec<[f32; 2]>)],
    goal: Option<[f64; 2]>,
) -> PlotResult {
    root.fill(&WHITE).map_err(e2s)?;
    let mut xs: Vec<f64> = Vec::new();
    let mut ys: Vec<f64> = Vec::new();
    for (_, t) in series {
        xs.extend(t.iter().map(|p| p[0] as f64));
        ys.extend(t.iter().map(|p| p[1] as f64));
    }
    for (c, r) in obstacles {
        xs.extend([c[0] - r - band, c[0] + r + band]);
        ys.extend([c[1] - r - band, c[1] + r + band]);
    }
    if let Some(g) = goal {
        xs.push(g[0]);
        ys.push(g[1]);
    }
    let (x0, x1) = (
        xs.iter().copied().fold(f64::INFINITY, f64::min) - 0.2,
        xs.iter().copied().fold(f64::NEG_INFINITY, f64::max) + 0.2,
    );
    let (y0, y1) = (
        ys.iter().copied().fold(f64::INFINITY, f64::min) - 0.2,
        ys.iter().copied().fold(f64::NEG_INFINITY, f64::max) + 0.2,
    );
    // Equal aspect: widen the shorter side.
    let (w, h) = (x1 - x0, y1 - y0);
    let (x0, x1, y0, y1) = if w > h {
        let d = (w - h) / 2.0;
        (x0, x1, y0 - d, y1 + d)
    } else {
        let d = (h - w) / 2.0;
        (x0 - d, x1 + d, y0, y1)
    };
    let mut chart = ChartBuilder::on(root)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(44)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(e2s)?;
    chart
        .configure_mesh()
        .x_desc("x [m]")
        .y_desc("y [m]")
        .draw()
        .map_err(e2s)?;
    let circle = |c: [f64; 2], r: f64| -> Vec<(f64, f64)> {
        (0..=120)
            .map(|i| {
                let a = std::f64::consts::TAU * i as f64 / 120.0;
                (c[0] + r * a.cos(), c[1] + r * a.sin())
            })
            .collect()
    };
    for (c, r) in obstacles {
        // Noisy band of the robot's centre: where ρ² − d² + w crosses 0 for
        // |w| ≤ 2σ, ρ the obstacle radius grown by the robot's.
        let rho = r + grow;
        let outer = (rho * rho + band).sqrt();
        let inner = (rho * rho - band).max(0.0).sqrt();
        chart
            .draw_series(std::iter::once(Polygon::new(
                circle(*c, outer),
                RGBColor(255, 190, 120).mix(0.35).filled(),
            )))
            .map_err(e2s)?;
        chart
            .draw_series(std::iter::once(PathElement::new(
                circle(*c, inner),
                RGBColor(230, 140, 60),
            )))
            .map_err(e2s)?;
        chart
            .draw_series(std::iter::once(Polygon::new(
                circle(*c, *r),
                RGBColor(200, 60, 50).mix(0.8).filled(),
            )))
            .map_err(e2s)?;
    }
    for (i, (name, t)) in series.iter().enumerate() {
        let col = COLORS[i % COLORS.len()];
        chart
            .draw_series(LineSeries::new(
                t.iter().map(|p| (p[0] as f64, p[1] as f64)),
                col.stroke_width(2),
            ))
            .map_err(e2s)?
            .label(name.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], col.stroke_width(2)));
    }
    if let Some(g) = goal {
        chart
            .draw_series(std::iter::once(Cross::new(
                (g[0], g[1]),
                8,
                BLACK.stroke_width(2),
            )))
            .map_err(e2s)?;
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(e2s)?;
    root.present().map_err(e2s)
}

/// A named series of `(x, mean, lo, hi)` points.
type XySeries = (String, Vec<(f64, f64, f64, f64)>);

fn draw_xy<DB: DrawingBackend>(
    root: &DrawingArea<DB, PlotShift>,
    title: &str,
    xdesc: &str,
    ydesc: &str,
    series: &[XySeries],
    hline: Option<(f64, &str)>,
) -> PlotResult {
    root.fill(&WHITE).map_err(e2s)?;
    let pts = series.iter().flat_map(|(_, v)| v.iter());
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for &(x, _, lo, hi) in pts {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(lo);
        y1 = y1.max(hi);
    }
    if let Some((h, _)) = hline {
        y0 = y0.min(h);
        y1 = y1.max(h);
    }
    if !(x0.is_finite() && y0.is_finite()) {
        return Err("no finite points to plot".into());
    }
    let dx = (x1 - x0).max(1e-3) * 0.08;
    let dy = (y1 - y0).max(1e-3) * 0.1;
    // Headroom above the data for the legend (upper left), so it covers no line.
    let top = y1 + 4.0 * dy;
    let mut chart = ChartBuilder::on(root)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(56)
        .build_cartesian_2d(
            (x0 - dx)..(x1 + dx),
            (y0 - dy).max(if y0 >= 0.0 { 0.0 } else { f64::NEG_INFINITY })..top,
        )
        .map_err(e2s)?;
    chart
        .configure_mesh()
        .x_desc(xdesc)
        .y_desc(ydesc)
        .draw()
        .map_err(e2s)?;
    if let Some((h, label)) = hline {
        chart
            .draw_series(LineSeries::new(
                vec![(x0 - dx, h), (x1 + dx, h)],
                BLACK.stroke_width(1),
            ))
            .map_err(e2s)?
            .label(label.to_owned())
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK));
    }
    for (i, (name, v)) in series.iter().enumerate() {
        let col = COLORS[i % COLORS.len()];
        let mut v = v.clone();
        v.sort_by(|a, b| a.0.total_cmp(&b.0));
        chart
            .draw_series(LineSeries::new(
                v.iter().map(|p| (p.0, p.1)),
                col.stroke_width(2),
            ))
            .map_err(e2s)?
            .label(name.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], col.stroke_width(2)));
        chart
            .draw_series(
                v.iter()
                    .map(|p| ErrorBar::new_vertical(p.0, p.2, p.1, p.3, col.filled(), 6)),
            )
            .map_err(e2s)?;
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(e2s)?;
    root.present().map_err(e2s)
}

fn draw_hist<DB: DrawingBackend>(
    root: &DrawingArea<DB, PlotShift>,
    title: &str,
    series: &[(String, Vec<f64>)],
) -> PlotResult {
    root.fill(&WHITE).map_err(e2s)?;
    let all: Vec<f64> = series
        .iter()
        .flat_map(|(_, v)| v.iter().copied())
        .filter(|x| x.is_finite() && *x > 0.0)
        .collect();
    if all.is_empty() {
        return Err("no latencies".into());
    }
    let lmax = all.iter().copied().fold(0.0, f64::max).log10().ceil();
    let lmin = all
        .iter()
        .copied()
        .fold(f64::INFINITY, f64::min)
        .log10()
        .floor();
    let nb = 40usize;
    let w = (lmax - lmin) / nb as f64;
    let mut hists = Vec::new();
    let mut ymax = 0.0f64;
    for (name, v) in series {
        let mut h = vec![0usize; nb];
        for x in v.iter().filter(|x| x.is_finite() && **x > 0.0) {
            let b = (((x.log10() - lmin) / w) as usize).min(nb - 1);
            h[b] += 1;
        }
        let tot = v.len().max(1) as f64;
        let hf: Vec<f64> = h.iter().map(|c| *c as f64 / tot).collect();
        ymax = ymax.max(hf.iter().copied().fold(0.0, f64::max));
        hists.push((name.clone(), hf));
    }
    let mut chart = ChartBuilder::on(root)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(56)
        .build_cartesian_2d(lmin..lmax, 0.0..ymax * 1.1)
        .map_err(e2s)?;
    chart
        .configure_mesh()
        .x_desc("log10 filter latency p50 per episode [µs]")
        .y_desc("fraction of episodes")
        .draw()
        .map_err(e2s)?;
    for (i, (name, h)) in hists.iter().enumerate() {
        let col = COLORS[i % COLORS.len()];
        let pts: Vec<(f64, f64)> = h
            .iter()
            .enumerate()
            .flat_map(|(b, y)| {
                let a = lmin + b as f64 * w;
                [(a, *y), (a + w, *y)]
            })
            .collect();
        chart
            .draw_series(LineSeries::new(pts, col.stroke_width(2)))
            .map_err(e2s)?
            .label(name.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], col.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(e2s)?;
    root.present().map_err(e2s)
}

fn series_label(c: &CellStats) -> String {
    match c.measure {
        None => c.filter.as_str().to_owned(),
        Some(m) => format!("{} ({}, ε={})", c.filter.as_str(), m.as_str(), c.epsilon),
    }
}

/// What [`write_report`] wrote, and what it noticed in the results.
#[derive(Debug, Default)]
pub struct ReportOutput {
    /// The files written.
    pub files: Vec<PathBuf>,
    /// Notes for the user: a torn last line ignored, records superseded by a
    /// later record of the same episode, records of several batch definitions.
    pub notes: Vec<String>,
}

/// Writes `report.md`, `report.json` and the plots into `dir`, each atomically.
/// Each episode counts once: the last record of its key. Lines that are not
/// records (other than a torn last line) are an error naming them.
pub fn write_report(results: &Path, dir: &Path) -> Result<ReportOutput, BatchError> {
    let read = read_results(results)?;
    let src = results.display().to_string();
    if !read.unreadable.is_empty() {
        return Err(BatchError::Unreadable {
            path: src,
            lines: read.unreadable,
        });
    }
    let mut notes = Vec::new();
    if read.torn_tail > 0 {
        notes.push(format!(
            "{src}: ignored a torn last line ({} bytes) of an interrupted run",
            read.torn_tail
        ));
    }
    let (records, superseded) = latest_by_key(read.records);
    if superseded > 0 {
        notes.push(format!(
            "{src}: {superseded} records superseded by a later record of the same episode (a resume after an edit) left out"
        ));
    }
    let mut batches: Vec<&str> = records.iter().map(|r| r.identity.batch.as_str()).collect();
    batches.sort_unstable();
    batches.dedup();
    if batches.len() > 1 {
        notes.push(format!(
            "{src}: WARNING: records of {} batch definitions (different `set`, `base_seed` or record format) are mixed in this file",
            batches.len()
        ));
    }
    if records.is_empty() {
        return Err(BatchError::Spec {
            path: src,
            message: "no episode records".into(),
        });
    }
    let cells = aggregate(&records);
    let mut files = Vec::new();
    let md = format!(
        "# Batch report\n\nSource: `{}` · {} episodes · {} cells. Intervals are 95% (Wilson for shares, normal for means).\n\n{}",
        results.display(),
        records.len(),
        cells.len(),
        markdown(&cells)
    );
    let md_path = dir.join("report.md");
    write_atomic(&md_path, md.as_bytes())?;
    files.push(md_path);
    let js_path = dir.join("report.json");
    let js = serde_json::to_string_pretty(&cells).map_err(|e| BatchError::Io {
        path: js_path.display().to_string(),
        source: std::io::Error::other(e),
    })?;
    write_atomic(&js_path, js.as_bytes())?;
    files.push(js_path);

    register_font();
    let plot_err = |p: &str, e: String| BatchError::Spec {
        path: p.to_owned(),
        message: format!("plot: {e}"),
    };
    // Trajectory overlays per scenario (first shift, first kept trajectory per cell).
    let mut scen: Vec<String> = records.iter().map(|r| r.job.scenario.clone()).collect();
    scen.sort();
    scen.dedup();
    for s in &scen {
        // The scene as the episodes ran it (records carry it with their trajectory).
        let Some(scene) = records
            .iter()
            .filter(|r| &r.job.scenario == s)
            .find_map(|r| r.scene.as_ref())
        else {
            if records
                .iter()
                .any(|r| &r.job.scenario == s && r.trajectory.is_some())
            {
                notes.push(format!(
                    "{src}: no trajectory plot of `{s}`: its records carry no scene (written before scenes were recorded); re-run the batch to draw it"
                ));
            }
            continue;
        };
        let obstacles: Vec<([f64; 2], f64)> = scene
            .obstacles
            .iter()
            .map(|o| (o.centre, o.radius_m))
            .collect();
        let band = scene.noise_band_m;
        let grow = if scene.robot_radius_m.is_finite() {
            scene.robot_radius_m
        } else {
            0.0
        };
        let first_shift = records
            .iter()
            .find(|r| &r.job.scenario == s)
            .map(|r| r.job.shift.label());
        let mut series: Vec<(String, Vec<[f32; 2]>)> = Vec::new();
        let mut seen = std::collections::BTreeSet::new();
        let mut recs: Vec<&EpisodeRecord> = records
            .iter()
            .filter(|r| &r.job.scenario == s && Some(r.job.shift.label()) == first_shift)
            .collect();
        recs.sort_by(|a, b| a.key.cmp(&b.key));
        for r in recs {
            if let Some(t) = &r.trajectory {
                let label = match r.job.measure {
                    None => r.job.filter.as_str().to_owned(),
                    Some(m) => format!(
                        "{} ({}, ε={})",
                        r.job.filter.as_str(),
                        m.as_str(),
                        r.job.epsilon
                    ),
                };
                if seen.insert(label.clone()) {
                    series.push((label, t.clone()));
                }
            }
        }
        if series.is_empty() {
            continue;
        }
        let goal = scene.goal;
        let title = format!(
            "{s}: robot-centre paths; red: obstacle, shaded: noisy band (±2σ) of the centre"
        );
        let stem = format!("trajectories-{s}");
        let out = render_both!(dir, stem, (900, 900), |root| {
            draw_trajectories(&root, &title, &obstacles, band, grow, &series, goal)
        })
        .map_err(|e| plot_err(&stem, e))?;
        files.extend(out);
    }
    // Violation probability against shift distance, per filter configuration.
    for s in &scen {
        let mut by: BTreeMap<String, Vec<(f64, f64, f64, f64)>> = BTreeMap::new();
        let mut alpha = 0.95;
        for c in cells.iter().filter(|c| &c.scenario == s) {
            alpha = c.alpha;
            let e = c.max_p_violation;
            by.entry(series_label(c))
                .or_default()
                .push((c.shift_w1, e.mean, e.lo, e.hi));
        }
        let distinct_w1 = {
            let mut w: Vec<i64> = by.values().flatten().map(|p| (p.0 * 1e9) as i64).collect();
            w.sort();
            w.dedup();
            w.len()
        };
        if distinct_w1 < 2 {
            continue;
        }
        let series: Vec<_> = by.into_iter().collect();
        let stem = format!("violation-vs-shift-{s}");
        let title = format!("{s}: max-over-steps true violation probability");
        let line = format!("1 − α = {:.2}", 1.0 - alpha);
        let out = render_both!(dir, stem, (900, 600), |root| {
            draw_xy(
                &root,
                &title,
                "W1(true, nominal)",
                "max_t P_true(h > 0) (mean, 95% CI)",
                &series,
                Some((1.0 - alpha, &line)),
            )
        })
        .map_err(|e| plot_err(&stem, e))?;
        files.extend(out);
    }
    // Conservatism against ε (unshifted cells of DR filters): time to goal (or
    // tracking RMSE) and path length, side by side.
    for s in &scen {
        let mut perf: BTreeMap<String, Vec<(f64, f64, f64, f64)>> = BTreeMap::new();
        let mut path: BTreeMap<String, Vec<(f64, f64, f64, f64)>> = BTreeMap::new();
        let mut reached_goal = false;
        for c in cells.iter().filter(|c| {
            &c.scenario == s && c.measure == Some(MeasureName::WassersteinBall) && c.shift == "none"
        }) {
            let e = if c.time_to_goal_secs.n > 0 {
                reached_goal = true;
                c.time_to_goal_secs
            } else {
                c.tracking_rmse_m
            };
            perf.entry(c.filter.as_str().to_owned())
                .or_default()
                .push((c.epsilon, e.mean, e.lo, e.hi));
            let p = c.path_length_m;
            path.entry(c.filter.as_str().to_owned())
                .or_default()
                .push((c.epsilon, p.mean, p.lo, p.hi));
        }
        if perf.values().all(|v| v.len() < 2) {
            continue;
        }
        let perf: Vec<_> = perf.into_iter().collect();
        let path: Vec<_> = path.into_iter().collect();
        let perf_desc = if reached_goal {
            "time to goal [s] (mean, 95% CI)"
        } else {
            "tracking RMSE [m] (mean, 95% CI)"
        };
        let stem = format!("conservatism-vs-epsilon-{s}");
        let left = format!(
            "{s}: {} against ε",
            perf_desc.split(" (").next().unwrap_or("")
        );
        let right = format!("{s}: path length against ε");
        let out = render_both!(dir, stem, (1200, 520), |root| {
            let halves = root.split_evenly((1, 2));
            draw_xy(&halves[0], &left, "ball radius ε", perf_desc, &perf, None).and_then(|_| {
                draw_xy(
                    &halves[1],
                    &right,
                    "ball radius ε",
                    "path length [m] (mean, 95% CI)",
                    &path,
                    None,
                )
            })
        })
        .map_err(|e| plot_err(&stem, e))?;
        files.extend(out);
    }
    // Latency histogram per filter.
    {
        let mut by: BTreeMap<String, Vec<f64>> = BTreeMap::new();
        for r in &records {
            by.entry(r.job.filter.as_str().to_owned())
                .or_default()
                .push(r.timing.latency_p50_us);
        }
        let series: Vec<_> = by.into_iter().collect();
        let stem = "latency".to_owned();
        let out = render_both!(dir, stem, (900, 600), |root| {
            draw_hist(&root, "filter latency per step", &series)
        })
        .map_err(|e| plot_err(&stem, e))?;
        files.extend(out);
    }
    Ok(ReportOutput { files, notes })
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
