//! `SafetyFilter::sensitivity_into` against central finite differences of the
//! filtered input `u*` itself (re-stepping at `x ± h e_i`, `u_nom ± h e_i`,
//! `θ ± h e_k` on the same samples), for every filter kind × each measure it
//! accepts on the unicycle (relative degree 1) and the planar quadcopter (2), with
//! circle obstacles in the way. The error of a column entry is
//! `|exact − fd| / max(1, |fd|)`; states where the active set changes within ±h
//! (central differences at h and h/2 disagree) are skipped and counted. Run with
//! `--nocapture` for the table of worst errors.
//!
//! Also: the exact x columns against the differenced path. The degenerate cases,
//! θ, bit-for-bit steps and allocations: `filter_sensitivity_cases.rs`.

mod sensitivity_common;

use drcbf_core::filter::{
    CbfMeasurement, ColumnSource, FilterKind, FilterSensitivity, FilterStatus, Objective,
    SafetyFilter,
};
use drcbf_core::risk::Measure;
use sensitivity_common::*;

const TOL: f64 = 1e-6;
const STATES: usize = 14;

#[derive(Default, Debug)]
struct Stats {
    checked: usize,
    active: usize,
    skipped: usize,
    relaxed: usize,
    wx: f64,
    wun: f64,
    wth: f64,
    x_sources: Vec<ColumnSource>,
}

/// Central differences of u* along a perturbation `u_of(±h)`; `None` at a kink
/// within ±h: the central differences at `h` and `h/2` then differ by the jump
/// of the derivative, where for a smooth u* they differ by `O(h²)` (≈ 1e-10).
fn fd_column(mut u_of: impl FnMut(f64) -> Vec<f64>, u0: &[f64], h: f64) -> Option<Vec<f64>> {
    let (up, um) = (u_of(h), u_of(-h));
    let (up2, um2) = (u_of(0.5 * h), u_of(-0.5 * h));
    let mut col = Vec::with_capacity(u0.len());
    for k in 0..u0.len() {
        let c = (up[k] - um[k]) / (2.0 * h);
        let c2 = (up2[k] - um2[k]) / h;
        if (c - c2).abs() > 3e-7 * (1.0 + c.abs()) {
            return None;
        }
        col.push(c2);
    }
    Some(col)
}

/// The relative finite-difference step of u*: `1e-5`, or `1e-4` on a relaxed
/// step, whose QP (slack penalty 1e4) the solver answers to about `1e-11`
/// absolute, which a step of `1e-5` would turn into `1e-6` of differencing noise
/// (measured: the error there scales as 1/h). `SENS_FD_H` overrides both.
fn fd_step(relaxed: bool) -> f64 {
    std::env::var("SENS_FD_H")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(if relaxed { 1e-4 } else { 1e-5 })
}

fn err(a: f64, fd: f64) -> f64 {
    (a - fd).abs() / fd.abs().max(1.0)
}

/// Checks one state; `false` when skipped (a kink within ±h).
fn check_state(
    f: &mut SafetyFilter,
    x: &[f64],
    un: &[f64],
    s: &[Vec<f64>],
    st: &mut Stats,
    differenced_only: bool,
) -> bool {
    let refs: Vec<&[f64]> = s.iter().map(|v| v.as_slice()).collect();
    let out = f.step_with_samples(0.0, x, Some(un), &refs).expect("step");
    let u0 = out.u.clone();
    let active = out.diagnostics.obstacles.iter().any(|o| o.active);
    let relaxed = matches!(out.diagnostics.status, Some(FilterStatus::Relaxed { .. }));
    let mut sens = FilterSensitivity {
        differenced_only,
        ..FilterSensitivity::default()
    };
    f.sensitivity_into(&mut sens).expect("sensitivity");
    for v in sens
        .du_dx
        .iter()
        .chain(sens.du_dunom.iter())
        .chain(sens.du_dtheta.iter())
    {
        assert!(v.is_finite(), "non-finite derivative");
    }
    let (mut wx, mut wun, mut wth) = (0.0_f64, 0.0_f64, 0.0_f64);
    for i in 0..x.len() {
        let h = fd_step(relaxed) * x[i].abs().max(1.0);
        let col = fd_column(
            |d| {
                let mut xs = x.to_vec();
                xs[i] += d;
                u_at(f, &xs, un, s)
            },
            &u0,
            h,
        );
        let Some(col) = col else { return false };
        for (k, c) in col.iter().enumerate() {
            wx = wx.max(err(sens.du_dx[(k, i)], *c));
        }
    }
    for i in 0..un.len() {
        let col = fd_column(
            |d| {
                let mut us = un.to_vec();
                us[i] += d;
                u_at(f, x, &us, s)
            },
            &u0,
            fd_step(relaxed),
        );
        let Some(col) = col else { return false };
        for (k, c) in col.iter().enumerate() {
            wun = wun.max(err(sens.du_dunom[(k, i)], *c));
        }
    }
    let theta = f.parameters();
    for t in 0..theta.len() {
        let h = fd_step(relaxed) * theta[t].abs().max(1.0);
        let col = fd_column(
            |d| {
                let mut th = theta.clone();
                th[t] += d;
                f.set_parameters(&th).expect("θ");
                let u = u_at(f, x, un, s);
                f.set_parameters(&theta).expect("θ back");
                u
            },
            &u0,
            h,
        );
        let Some(col) = col else { return false };
        for (k, c) in col.iter().enumerate() {
            wth = wth.max(err(sens.du_dtheta[(k, t)], *c));
        }
    }
    st.checked += 1;
    st.active += active as usize;
    st.relaxed += relaxed as usize;
    st.wx = st.wx.max(wx);
    st.wun = st.wun.max(wun);
    st.wth = st.wth.max(wth);
    st.x_sources.clone_from(&sens.flags.x_columns);
    true
}

fn run_combo(
    robot: Robot,
    kind: FilterKind,
    mname: &str,
    measure: Measure,
    objective: Objective,
    meas: CbfMeasurement,
    seed: u64,
) -> Option<Stats> {
    let mut f = filter(robot, kind, measure, objective.clone(), meas)?;
    let mut rng = Rng(seed);
    let mut st = Stats::default();
    let n_obs = f.barriers().len();
    for _ in 0..STATES {
        let (x, un, s) = draw(robot, &mut rng, n_obs);
        if !check_state(&mut f, &x, &un, &s, &mut st, false) {
            st.skipped += 1;
        }
    }
    let obj = if matches!(objective, Objective::MinNorm) {
        "min-norm"
    } else {
        "clf"
    };
    let src = if st.x_sources.iter().all(|s| *s == ColumnSource::Exact) {
        "exact"
    } else {
        "differenced"
    };
    println!(
        "{:9} {:17} {:20} {:8} states {:2} (active {:2}, relaxed {:2}, skipped {:2}) | du_dx {:8.1e} du_dunom {:8.1e} du_dtheta {:8.1e} | x columns {src}",
        format!("{robot:?}"),
        format!("{}{}", kind.as_str(), if meas == CbfMeasurement::OneSample { "(1)" } else { "" }),
        mname,
        obj,
        st.checked,
        st.active,
        st.relaxed,
        st.skipped,
        st.wx,
        st.wun,
        st.wth
    );
    Some(st)
}

fn assert_stats(st: &Stats, what: &str) {
    assert!(
        st.checked >= 8,
        "{what}: only {} states checked",
        st.checked
    );
    assert!(
        st.active >= 3,
        "{what}: only {} states with an active row",
        st.active
    );
    assert!(st.wx <= TOL, "{what}: du_dx error {:.2e}", st.wx);
    assert!(st.wun <= TOL, "{what}: du_dunom error {:.2e}", st.wun);
    assert!(st.wth <= TOL, "{what}: du_dtheta error {:.2e}", st.wth);
}

#[test]
fn unicycle_every_kind_and_measure_matches_finite_differences_of_u() {
    let mut seed = 17;
    for objective in [Objective::MinNorm, clf(Robot::Unicycle)] {
        for (kind, meas) in [
            (FilterKind::None, CbfMeasurement::NoiseFree),
            (FilterKind::Cbf, CbfMeasurement::NoiseFree),
            (FilterKind::Cbf, CbfMeasurement::OneSample),
        ] {
            seed += 1;
            let st = run_combo(
                Robot::Unicycle,
                kind,
                "-",
                Measure::Worst,
                objective.clone(),
                meas,
                seed,
            )
            .expect("filter");
            if kind == FilterKind::None {
                assert!(st.checked >= 8 && st.wx <= TOL && st.wun <= TOL && st.wth <= TOL);
            } else {
                assert_stats(&st, &format!("{kind:?}"));
                assert!(st.x_sources.iter().all(|s| *s == ColumnSource::Exact));
            }
        }
        for (mname, measure) in measures() {
            seed += 1;
            let st = run_combo(
                Robot::Unicycle,
                FilterKind::DrCbf,
                mname,
                measure,
                objective.clone(),
                CbfMeasurement::NoiseFree,
                seed,
            )
            .expect("filter");
            assert_stats(&st, &format!("dr-cbf {mname}"));
            assert!(
                st.x_sources.iter().all(|s| *s == ColumnSource::Exact),
                "{mname}"
            );
        }
        // State-dependent noise: ∇²R has the noise scale's curvature terms.
        for (mname, measure) in measures() {
            if measure.is_baseline() && !matches!(measure, Measure::Gaussian { .. }) {
                continue;
            }
            seed += 1;
            let st = run_combo(
                Robot::UnicycleRim,
                FilterKind::DrCbf,
                mname,
                measure,
                objective.clone(),
                CbfMeasurement::NoiseFree,
                seed,
            )
            .expect("filter");
            assert_stats(&st, &format!("dr-cbf rim {mname}"));
            assert!(
                st.x_sources.iter().all(|s| *s == ColumnSource::Exact),
                "{mname}"
            );
        }
        for (mname, measure) in measures() {
            if !matches!(
                measure,
                Measure::Cvar { .. } | Measure::WassersteinBall { .. }
            ) {
                continue;
            }
            seed += 1;
            let st = run_combo(
                Robot::Unicycle,
                FilterKind::CvarCbc,
                mname,
                measure,
                objective.clone(),
                CbfMeasurement::NoiseFree,
                seed,
            )
            .expect("filter");
            assert_stats(&st, &format!("cvar-cbc {mname}"));
        }
    }
}

#[test]
fn quadcopter_high_order_kinds_match_finite_differences_of_u() {
    let mut seed = 101;
    for objective in [Objective::MinNorm, clf(Robot::Quad)] {
        seed += 1;
        let st = run_combo(
            Robot::Quad,
            FilterKind::Cbf,
            "-",
            Measure::Worst,
            objective.clone(),
            CbfMeasurement::NoiseFree,
            seed,
        )
        .expect("filter");
        assert_stats(&st, "cbf degree 2");
        for kind in [FilterKind::HoDrCbfExact, FilterKind::HoDrCbfApprox] {
            for (mname, measure) in measures() {
                seed += 1;
                let st = run_combo(
                    Robot::Quad,
                    kind,
                    mname,
                    measure,
                    objective.clone(),
                    CbfMeasurement::NoiseFree,
                    seed,
                )
                .expect("filter");
                assert_stats(&st, &format!("{kind:?} {mname}"));
            }
        }
        for measure in [
            Measure::Cvar { alpha: 0.9 },
            Measure::WassersteinBall {
                alpha: 0.9,
                epsilon: 0.02,
                support: None,
            },
        ] {
            seed += 1;
            let st = run_combo(
                Robot::Quad,
                FilterKind::CvarCbc,
                if matches!(measure, Measure::Cvar { .. }) {
                    "cvar"
                } else {
                    "wasserstein-ball"
                },
                measure,
                objective.clone(),
                CbfMeasurement::NoiseFree,
                seed,
            )
            .expect("filter");
            assert_stats(&st, "cvar-cbc degree 2");
        }
    }
}

#[test]
fn exact_state_columns_agree_with_the_differenced_path_on_degree_one_rows() {
    let mut worst = 0.0_f64;
    let mut rng = Rng(3);
    for (kind, measure) in [
        (FilterKind::Cbf, Measure::Worst),
        (FilterKind::DrCbf, Measure::Worst),
        (FilterKind::DrCbf, Measure::Cvar { alpha: 0.9 }),
        (
            FilterKind::DrCbf,
            Measure::WassersteinBall {
                alpha: 0.9,
                epsilon: 0.02,
                support: None,
            },
        ),
        (FilterKind::DrCbf, Measure::Gaussian { alpha: 0.9 }),
    ] {
        for objective in [Objective::MinNorm, clf(Robot::Unicycle)] {
            let robot = if kind == FilterKind::DrCbf {
                Robot::UnicycleRim
            } else {
                Robot::Unicycle
            };
            let mut f = filter(
                robot,
                kind,
                measure,
                objective.clone(),
                CbfMeasurement::NoiseFree,
            )
            .unwrap();
            for _ in 0..6 {
                let (x, un, s) = draw(Robot::Unicycle, &mut rng, 2);
                let exact = sens_at(&mut f, &x, &un, &s);
                let mut diff = FilterSensitivity {
                    differenced_only: true,
                    ..FilterSensitivity::default()
                };
                f.sensitivity_into(&mut diff).unwrap();
                assert!(exact
                    .flags
                    .x_columns
                    .iter()
                    .all(|c| *c == ColumnSource::Exact));
                assert!(diff
                    .flags
                    .x_columns
                    .iter()
                    .all(|c| *c == ColumnSource::Central));
                for (a, b) in exact.du_dx.iter().zip(diff.du_dx.iter()) {
                    worst = worst.max((a - b).abs() / b.abs().max(1.0));
                }
                for (a, b) in exact.du_dtheta.iter().zip(diff.du_dtheta.iter()) {
                    worst = worst.max((a - b).abs() / b.abs().max(1.0));
                }
            }
        }
    }
    println!("exact vs differenced QP data, worst relative difference {worst:.1e}");
    assert!(
        worst < 1e-7,
        "exact and differenced x columns differ by {worst:.2e}"
    );
}
