//! The report's figures: which plots a batch's records and cells make, each
//! drawn to PNG and SVG and written atomically.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use plotters::prelude::*;

use drcbf_core::batch::{uses_epsilon, BatchError, EpisodeRecord};
use drcbf_core::filter::FilterKind;
use drcbf_core::fsio::AtomicFile;
use drcbf_core::scenario::MeasureName;

use super::cells::CellStats;
use super::draw::{
    draw_hist, draw_markers, draw_trajectories, draw_xy, e2s, register_font, KindSeries, PlotResult,
};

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

/// A plot that failed, as the report's error.
fn plot_err(p: &str, e: String) -> BatchError {
    BatchError::Spec {
        path: p.to_owned(),
        message: format!("plot: {e}"),
    }
}

/// Draws every figure of the report into `dir`, adding the files to `files` and
/// what it could not draw to `notes`.
pub(super) fn write_figures(
    dir: &Path,
    src: &str,
    records: &[EpisodeRecord],
    cells: &[CellStats],
    files: &mut Vec<PathBuf>,
    notes: &mut Vec<String>,
) -> Result<(), BatchError> {
    register_font();
    // Every title starts with the batch's name (records of older formats: the file).
    let batch = records
        .iter()
        .map(|r| r.identity.batch_name.as_str())
        .find(|n| !n.is_empty())
        .unwrap_or(src)
        .to_owned();
    // Trajectory overlays per scenario (first shift, first kept trajectory per cell).
    let mut scen: Vec<String> = records.iter().map(|r| r.job.scenario.clone()).collect();
    scen.sort();
    scen.dedup();
    trajectory_plots(dir, src, &batch, records, &scen, files, notes)?;
    // Violation probability against shift distance, per filter configuration.
    violation_plots(dir, &batch, cells, &scen, files)?;
    // Conservatism against ε (unshifted cells of DR filters): time to goal (or
    // tracking RMSE) and path length, side by side.
    conservatism_plots(dir, &batch, cells, &scen, files)?;
    // Conservatism against N (unshifted, samples of the world): what each risk
    // layer's promise costs as the data grows.
    conservatism_vs_n_plots(dir, &batch, cells, &scen, files)?;
    // The CVaR slack R − CVaR_world against ε, per N and samples source.
    cvar_slack_plots(dir, &batch, cells, &scen, files)?;
    // Latency histogram per filter.
    latency_plot(dir, &batch, records, files)
}

/// The robot-centre paths of each scenario over its obstacles.
fn trajectory_plots(
    dir: &Path,
    src: &str,
    batch: &str,
    records: &[EpisodeRecord],
    scen: &[String],
    files: &mut Vec<PathBuf>,
    notes: &mut Vec<String>,
) -> Result<(), BatchError> {
    for s in scen {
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
                let config = config_label(r.job.filter, r.job.measure, r.job.epsilon);
                if seen.insert(config.clone()) {
                    series.push((format!("{config}, seed {}", r.job.seed), t.clone()));
                }
            }
        }
        if series.is_empty() {
            continue;
        }
        let goal = scene.goal;
        let title = format!(
            "{batch} · {s} · shift {}: robot-centre paths (obstacle red, ±2σ noisy band shaded)",
            first_shift.as_deref().unwrap_or("none")
        );
        let stem = format!("trajectories-{}", file_label(s));
        let out = render_both!(dir, stem, (900, 900), |root| {
            draw_trajectories(&root, &title, &obstacles, band, grow, &series, goal)
        })
        .map_err(|e| plot_err(&stem, e))?;
        files.extend(out);
    }
    Ok(())
}

/// `(x, mean, lo, hi)` of a plotted estimate.
type Point = (f64, f64, f64, f64);

/// `v` sorted, each value once.
fn sorted_unique<T: Ord>(mut v: Vec<T>) -> Vec<T> {
    v.sort();
    v.dedup();
    v
}

/// One panel per samples source and N (a question each: how does this
/// configuration hold up as the world moves?); filters without a risk layer read
/// no N and appear in every panel of their source.
fn panel_keys(here: &[&CellStats]) -> Vec<(String, usize)> {
    let keys = sorted_unique(
        here.iter()
            .filter(|c| c.measure.is_some())
            .map(|c| (c.samples.clone(), c.n_samples))
            .collect(),
    );
    if !keys.is_empty() {
        return keys;
    }
    sorted_unique(here.iter().map(|c| c.samples.clone()).collect())
        .into_iter()
        .map(|src| (src, 0))
        .collect()
}

/// The max-over-steps violation probability against the shift's W1, per scenario.
fn violation_plots(
    dir: &Path,
    batch: &str,
    cells: &[CellStats],
    scen: &[String],
    files: &mut Vec<PathBuf>,
) -> Result<(), BatchError> {
    for s in scen {
        let here: Vec<&CellStats> = cells.iter().filter(|c| &c.scenario == s).collect();
        let distinct_w1 =
            sorted_unique(here.iter().map(|c| (c.shift_w1 * 1e9) as i64).collect()).len();
        if distinct_w1 < 2 {
            continue;
        }
        let alpha = here.first().map_or(0.95, |c| c.alpha);
        let keys = panel_keys(&here);
        // Colours by configuration across the whole figure, so a colour means one
        // thing in every panel.
        let all_configs = sorted_unique(
            here.iter()
                .map(|c| config_label(c.filter, c.measure, c.epsilon))
                .collect(),
        );
        let all_kinds = sorted_unique(here.iter().map(|c| c.shift_kind.clone()).collect());
        let panels: Vec<Panel> = keys
            .iter()
            .map(|(src, n)| {
                let members: Vec<&CellStats> = here
                    .iter()
                    .copied()
                    .filter(|c| &c.samples == src && (c.measure.is_none() || c.n_samples == *n))
                    .collect();
                let title = if keys.len() > 1 || *n > 0 {
                    format!("{src} samples · N = {n}")
                } else {
                    format!("{src} samples")
                };
                panel(title, &members, &all_configs, &all_kinds)
            })
            .collect();
        let mut sources: Vec<&String> = keys.iter().map(|(s, _)| s).collect();
        sources.dedup();
        let ns = sorted_unique(keys.iter().map(|(_, n)| *n).collect());
        let (rows, cols) = if panels.len() == 1 {
            (1, 1)
        } else {
            (sources.len(), ns.len())
        };
        let size = (
            (900 / cols.max(1) as u32).max(600) * cols as u32,
            (600 / rows.max(1) as u32).max(480) * rows as u32 + 40,
        );
        let stem = format!("violation-vs-shift-{s}");
        let title = format!("{batch} · {s}: largest true violation probability against the shift");
        let line = format!("1 − α = {:.2}", 1.0 - alpha);
        let out = render_both!(dir, stem, size, |root| {
            root.fill(&WHITE).map_err(e2s)?;
            let (head, body) = root.split_vertically(40);
            head.titled(&title, ("sans-serif", 22)).map_err(e2s)?;
            let areas = body.split_evenly((rows, cols));
            // The sample-* shifts sit at W1 = r from each step's samples, not from
            // the nominal: the axis says so when they are present.
            let xlabel = if here.iter().any(|c| c.shift_kind.starts_with("sample-")) {
                "W1 of the world's law from the nominal (sample-*: from the step's samples), as h"
            } else {
                "W1 of the world's law from the nominal (as h)"
            };
            for (key, p) in keys.iter().zip(&panels) {
                // Panels by source (rows) and N (columns).
                let r = sources.iter().position(|x| **x == key.0).unwrap_or(0);
                let c = ns.iter().position(|x| *x == key.1).unwrap_or(0);
                let at = if panels.len() == 1 { 0 } else { r * cols + c };
                draw_markers(
                    &areas[at],
                    &p.title,
                    xlabel,
                    "max over steps of P_true(h > 0), mean, 95% CI",
                    &p.configs,
                    &p.kinds,
                    &p.series,
                    Some((1.0 - alpha, &line)),
                )?;
            }
            Ok(())
        })
        .map_err(|e| plot_err(&stem, e))?;
        files.extend(out);
    }
    Ok(())
}

/// One panel of the shift figure: its configurations (colours), shift kinds
/// (markers) and curves.
struct Panel {
    title: String,
    configs: Vec<String>,
    kinds: Vec<String>,
    series: Vec<KindSeries>,
}

/// The panel of `members`: a curve per configuration and shift kind, never
/// joining two kinds; `configs` and `kinds` (the figure's) fix each
/// configuration's colour and each kind's marker.
fn panel(title: String, members: &[&CellStats], configs: &[String], kinds: &[String]) -> Panel {
    let mut by: BTreeMap<(String, String), Vec<Point>> = BTreeMap::new();
    for c in members {
        let e = c.max_p_violation;
        by.entry((
            config_label(c.filter, c.measure, c.epsilon),
            c.shift_kind.clone(),
        ))
        .or_default()
        .push((c.shift_w1, e.mean, e.lo, e.hi));
    }
    let (configs, kinds) = (configs.to_vec(), kinds.to_vec());
    let series = by
        .into_iter()
        .map(|((c, k), points)| KindSeries {
            config: configs.iter().position(|x| *x == c).unwrap_or(0),
            kind: kinds.iter().position(|x| *x == k).unwrap_or(0),
            points,
        })
        .collect();
    Panel {
        title,
        configs,
        kinds,
        series,
    }
}

/// Time to goal (or tracking RMSE) and path length against ε, per scenario.
fn conservatism_plots(
    dir: &Path,
    batch: &str,
    cells: &[CellStats],
    scen: &[String],
    files: &mut Vec<PathBuf>,
) -> Result<(), BatchError> {
    for s in scen {
        let mut perf: BTreeMap<String, Vec<(f64, f64, f64, f64)>> = BTreeMap::new();
        let mut path: BTreeMap<String, Vec<(f64, f64, f64, f64)>> = BTreeMap::new();
        let mut reached_goal = false;
        for c in cells.iter().filter(|c| {
            &c.scenario == s && c.measure == Some(MeasureName::WassersteinBall) && c.shift == "none"
        }) {
            let (e, goal) = performance(c);
            reached_goal |= goal;
            // The legend names the measure and the samples' source with the filter.
            let name = format!(
                "{} (wasserstein-ball, N={}, {} samples)",
                c.filter.as_str(),
                c.n_samples,
                c.samples
            );
            // An estimate without episodes (no goal reached) has no point.
            if e.mean.is_finite() {
                perf.entry(name.clone())
                    .or_default()
                    .push((c.epsilon, e.mean, e.lo, e.hi));
            }
            let p = c.path_length_m;
            path.entry(name)
                .or_default()
                .push((c.epsilon, p.mean, p.lo, p.hi));
        }
        if perf.values().all(|v| v.len() < 2) {
            continue;
        }
        let perf: Vec<_> = perf.into_iter().collect();
        let path: Vec<_> = path.into_iter().collect();
        let perf_desc = performance_desc(reached_goal);
        let stem = format!("conservatism-vs-epsilon-{s}");
        let left = format!(
            "{batch} · {s}: {} against ε",
            perf_desc.split(" (").next().unwrap_or("")
        );
        let right = format!("{batch} · {s}: path length against ε (no shift)");
        let out = render_both!(dir, stem, (1200, 520), |root| {
            let halves = root.split_evenly((1, 2));
            draw_xy(
                &halves[0],
                &left,
                "ball radius ε (as h)",
                perf_desc,
                &perf,
                None,
            )
            .and_then(|_| {
                draw_xy(
                    &halves[1],
                    &right,
                    "ball radius ε (as h)",
                    "path length [m] (mean, 95% CI)",
                    &path,
                    None,
                )
            })
        })
        .map_err(|e| plot_err(&stem, e))?;
        files.extend(out);
    }
    Ok(())
}

/// Minimum clearance and time to goal (or tracking RMSE) against N, one series per
/// risk-layer configuration, in the unshifted cells whose samples are the world's
/// (the data-driven setting where every method's premise can hold).
fn conservatism_vs_n_plots(
    dir: &Path,
    batch: &str,
    cells: &[CellStats],
    scen: &[String],
    files: &mut Vec<PathBuf>,
) -> Result<(), BatchError> {
    for s in scen {
        let mut clear: BTreeMap<String, Vec<(f64, f64, f64, f64)>> = BTreeMap::new();
        let mut perf: BTreeMap<String, Vec<(f64, f64, f64, f64)>> = BTreeMap::new();
        let mut reached_goal = false;
        for c in cells.iter().filter(|c| {
            &c.scenario == s && c.measure.is_some() && c.shift == "none" && c.samples == "world"
        }) {
            let name = config_label(c.filter, c.measure, c.epsilon);
            let x = (c.n_samples as f64).log10();
            let m = c.min_clearance_m;
            if m.mean.is_finite() {
                clear
                    .entry(name.clone())
                    .or_default()
                    .push((x, m.mean, m.lo, m.hi));
            }
            let (e, goal) = performance(c);
            reached_goal |= goal;
            if e.mean.is_finite() {
                perf.entry(name).or_default().push((x, e.mean, e.lo, e.hi));
            }
        }
        if clear.values().all(|v| v.len() < 2) {
            continue;
        }
        let clear: Vec<_> = clear.into_iter().collect();
        let perf: Vec<_> = perf.into_iter().collect();
        let perf_desc = performance_desc(reached_goal);
        let stem = format!("conservatism-vs-n-{s}");
        let title = format!(
            "{batch} · {s}: what each risk layer costs against N (no shift, world samples)"
        );
        let right = format!("{} against N", perf_desc.split(" (").next().unwrap_or(""));
        let out = render_both!(dir, stem, (1200, 560), |root| {
            root.fill(&WHITE).map_err(e2s)?;
            let (head, body) = root.split_vertically(40);
            head.titled(&title, ("sans-serif", 20)).map_err(e2s)?;
            let halves = body.split_evenly((1, 2));
            draw_xy(
                &halves[0],
                "min clearance against N",
                "log10 N (samples a step)",
                "min clearance [m] (mean, 95% CI)",
                &clear,
                None,
            )
            .and_then(|_| {
                draw_xy(
                    &halves[1],
                    &right,
                    "log10 N (samples a step)",
                    perf_desc,
                    &perf,
                    None,
                )
            })
        })
        .map_err(|e| plot_err(&stem, e))?;
        files.extend(out);
    }
    Ok(())
}

/// The mean CVaR slack `R − CVaR_world` over the held steps (the margin the ball
/// pays above the world's own CVaR) against ε, one series per filter, N and
/// samples source, in the unshifted cells.
fn cvar_slack_plots(
    dir: &Path,
    batch: &str,
    cells: &[CellStats],
    scen: &[String],
    files: &mut Vec<PathBuf>,
) -> Result<(), BatchError> {
    for s in scen {
        let mut by: BTreeMap<String, Vec<(f64, f64, f64, f64)>> = BTreeMap::new();
        for c in cells.iter().filter(|c| {
            &c.scenario == s
                && c.measure == Some(MeasureName::WassersteinBall)
                && c.shift == "none"
                && c.mean_cvar_slack.is_finite()
        }) {
            let name = format!(
                "{} (N={}, {} samples)",
                c.filter.as_str(),
                c.n_samples,
                c.samples
            );
            // The band runs from the smallest slack of the cell to its mean.
            by.entry(name).or_default().push((
                c.epsilon,
                c.mean_cvar_slack,
                c.min_cvar_slack.min(c.mean_cvar_slack),
                c.mean_cvar_slack,
            ));
        }
        if by.values().all(|v| v.len() < 2) {
            continue;
        }
        let series: Vec<_> = by.into_iter().collect();
        let stem = format!("cvar-slack-vs-epsilon-{s}");
        let title = format!("{batch} · {s}: R − CVaR_world on the held steps (no shift)");
        let out = render_both!(dir, stem, (900, 600), |root| {
            draw_xy(
                &root,
                &title,
                "ball radius ε (as h)",
                "R − CVaR_world (mean; bar down to the smallest)",
                &series,
                Some((0.0, "0: R equals the world's CVaR")),
            )
        })
        .map_err(|e| plot_err(&stem, e))?;
        files.extend(out);
    }
    Ok(())
}

/// The histogram of the per-episode filter latency, per filter.
fn latency_plot(
    dir: &Path,
    batch: &str,
    records: &[EpisodeRecord],
    files: &mut Vec<PathBuf>,
) -> Result<(), BatchError> {
    let mut by: BTreeMap<String, Vec<f64>> = BTreeMap::new();
    for r in records {
        by.entry(r.job.filter.as_str().to_owned())
            .or_default()
            .push(r.timing.latency_p50_us);
    }
    let series: Vec<_> = by.into_iter().collect();
    // Unfiltered episodes (`none`) time no filter: with nothing else there is no
    // latency to draw, and no figure rather than a failed report.
    if !series
        .iter()
        .any(|(_, v)| v.iter().any(|x| x.is_finite() && *x > 0.0))
    {
        return Ok(());
    }
    let stem = "latency".to_owned();
    let out = render_both!(dir, stem, (900, 600), |root| {
        draw_hist(
            &root,
            &format!("{batch}: filter step latency (this machine)"),
            &series,
        )
    })
    .map_err(|e| plot_err(&stem, e))?;
    files.extend(out);
    Ok(())
}

/// A cell's task performance: time to goal where episodes reached it (`true`),
/// else the tracking RMSE (`false`).
fn performance(c: &CellStats) -> (super::cells::Estimate, bool) {
    if c.time_to_goal_secs.n > 0 {
        (c.time_to_goal_secs, true)
    } else {
        (c.tracking_rmse_m, false)
    }
}

/// The axis label of [`performance`].
fn performance_desc(reached_goal: bool) -> &'static str {
    if reached_goal {
        "time to goal [s] (mean, 95% CI)"
    } else {
        "tracking RMSE [m] (mean, 95% CI)"
    }
}

/// The legend name of a filter configuration: the filter, and its measure with ε
/// where the measure reads it.
fn config_label(filter: FilterKind, measure: Option<MeasureName>, epsilon: f64) -> String {
    match measure {
        None => filter.as_str().to_owned(),
        Some(m) if uses_epsilon(m) => format!("{} ({}, ε={epsilon})", filter.as_str(), m.as_str()),
        Some(m) => format!("{} ({})", filter.as_str(), m.as_str()),
    }
}

/// A scenario's label as part of a file name: a scenario file named by its path
/// (`scenarios/arm.toml`, `/abs/quadrotor.toml`) by its stem, and anything outside
/// `[A-Za-z0-9_.-]` as `_`, so the figure lands in the report's folder and not in
/// folders its path names.
fn file_label(scenario: &str) -> String {
    let name = match scenario.strip_suffix(".toml") {
        Some(path) => std::path::Path::new(path)
            .file_name()
            .map_or_else(|| path.to_string(), |n| n.to_string_lossy().into_owned()),
        None => scenario.to_string(),
    };
    name.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.') {
                c
            } else {
                '_'
            }
        })
        .collect()
}

#[cfg(test)]
mod file_label_tests {
    use super::file_label;

    #[test]
    fn a_scenario_path_is_a_flat_file_name() {
        assert_eq!(file_label("dubins"), "dubins");
        assert_eq!(file_label("scenarios/arm.toml"), "arm");
        assert_eq!(
            file_label("/work/main/scenarios/quadrotor.toml"),
            "quadrotor"
        );
        assert_eq!(file_label("a b/c"), "a_b_c");
    }
}
