//! `SafetyFilter::sensitivity_into` against central finite differences of the
//! filtered input `u*` itself (re-stepping at `x ± h e_i`, `u_nom ± h e_i`,
//! `θ ± h e_k` on the same samples), for every filter kind × each measure it
//! accepts on the unicycle (relative degree 1) and the planar quadcopter (2), with
//! circle obstacles in the way. The error of a column entry is
//! `|exact − fd| / max(1, |fd|)`; states where the active set changes within ±h
//! (one-sided differences disagree) are skipped and counted. Run with
//! `--nocapture` for the table of worst errors.
//!
//! Also: the exact x columns against the differenced path, each degenerate case's
//! documented behaviour, θ's names and checked setter, the step bit for bit
//! unchanged by a sensitivity, and no allocation after the first call.

use drcbf_core::barrier::{Barrier, CircularObstacle};
use drcbf_core::dynamics::{PlanarQuadcopter, QuadcopterParams, Unicycle, UnicycleParams};
use drcbf_core::filter::{
    CbfMeasurement, ColumnSource, FilterConfig, FilterError, FilterKind, FilterSensitivity,
    FilterStatus, Gains, Objective, SafetyFilter, SampleRefresh,
};
use drcbf_core::noise::Noise;
use drcbf_core::risk::{Measure, Support};

use drcbf_testkit::alloc::count;

#[global_allocator]
static GLOBAL: drcbf_testkit::alloc::Counting = drcbf_testkit::alloc::Counting;

const N: usize = 37;
const STATES: usize = 14;
const TOL: f64 = 1e-6;

/// A small deterministic generator (xorshift64*) with uniform and normal draws.
struct Rng(u64);
impl Rng {
    fn u(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        let v = self.0.wrapping_mul(0x2545_F491_4F6C_DD1D);
        (v >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * self.u()
    }
    fn normal(&mut self) -> f64 {
        let (u1, u2) = (self.u().max(1e-300), self.u());
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

fn support() -> Support {
    Support { lo: -0.2, hi: 0.2 }
}

fn measures() -> Vec<(&'static str, Measure)> {
    vec![
        ("mean", Measure::Mean),
        ("worst", Measure::Worst),
        ("cvar", Measure::Cvar { alpha: 0.9 }),
        (
            "paper-case2",
            Measure::PaperCase2 {
                alpha: 0.9,
                lambda: 5.0,
                support: support(),
            },
        ),
        (
            "wasserstein-penalty",
            Measure::WassersteinPenalty {
                alpha: 0.9,
                lambda: 5.0,
                support: support(),
            },
        ),
        (
            "wasserstein-ball",
            Measure::WassersteinBall {
                alpha: 0.9,
                epsilon: 0.02,
                support: None,
            },
        ),
        ("gaussian", Measure::Gaussian { alpha: 0.9 }),
        ("moment", Measure::Moment { alpha: 0.9 }),
        ("conformal", Measure::Conformal { alpha: 0.8 }),
        (
            "sample-var",
            Measure::SampleVar {
                alpha: 0.8,
                delta: 0.1,
            },
        ),
    ]
}

#[derive(Clone, Copy, PartialEq, Debug)]
enum Robot {
    Unicycle,
    Quad,
}

fn obstacles(robot: Robot) -> Vec<Box<dyn Barrier>> {
    match robot {
        Robot::Unicycle => vec![
            Box::new(CircularObstacle::new("o", [1.5, 1.4], 0.5)),
            Box::new(CircularObstacle::new("p", [0.4, 2.3], 0.35)),
        ],
        Robot::Quad => vec![Box::new(CircularObstacle::new("o", [1.5, 1.5], 0.4))],
    }
}

fn filter(
    robot: Robot,
    kind: FilterKind,
    measure: Measure,
    objective: Objective,
    cbf_measurement: CbfMeasurement,
) -> Option<SafetyFilter> {
    let cfg = FilterConfig {
        kind,
        measure,
        cbf_measurement,
        n_samples: N,
        sampling: SampleRefresh::PerEpisode,
        noise: Noise::Gaussian {
            mean: 0.0,
            std: 0.05,
        },
        gains: vec![match robot {
            Robot::Unicycle => Gains { k1: 1.0, k2: 1.0 },
            Robot::Quad => Gains { k1: 2.0, k2: 3.0 },
        }],
        objective,
        // Paper case 2 is infeasible almost everywhere (its docs): every step is
        // relaxed. A moderate penalty keeps that QP well conditioned enough for
        // finite differences of u* to resolve 1e-6.
        slack_penalty: 100.0,
        seed: 5,
        ..FilterConfig::default()
    };
    let model: Box<dyn drcbf_core::dynamics::ControlAffine + Send + Sync> = match robot {
        Robot::Unicycle => Box::new(Unicycle::new(UnicycleParams::symmetric(2.0, 3.0).ok()?)),
        Robot::Quad => Box::new(PlanarQuadcopter::new(
            QuadcopterParams::new(0.5, 0.004, 0.15, 9.81, 6.0).ok()?,
        )),
    };
    SafetyFilter::new(cfg, model, obstacles(robot)).ok()
}

fn clf(robot: Robot) -> Objective {
    match robot {
        Robot::Unicycle => Objective::Clf {
            goal: vec![3.0, 3.0, 0.3],
            q_u: vec![1.0, 2.0, 0.5],
            q_delta: 10.0,
            rate: 0.7,
        },
        Robot::Quad => Objective::Clf {
            goal: vec![3.0, 3.0, 0.0, 0.0, 0.0, 0.0],
            q_u: vec![1.0, 1.5],
            q_delta: 10.0,
            rate: 0.5,
        },
    }
}

/// A random state near obstacle `o` heading into it, a nominal input into it, and
/// the samples.
fn draw(robot: Robot, rng: &mut Rng, n_obs: usize) -> (Vec<f64>, Vec<f64>, Vec<Vec<f64>>) {
    let samples = (0..n_obs)
        .map(|_| (0..N).map(|_| 0.05 * rng.normal()).collect())
        .collect();
    let phi = rng.range(-std::f64::consts::PI, std::f64::consts::PI);
    match robot {
        Robot::Unicycle => {
            let d = rng.range(0.62, 0.95);
            let (c, r) = ([1.5, 1.4], d);
            let p = [c[0] + r * phi.cos(), c[1] + r * phi.sin()];
            let th = rng.range(-3.0, 3.0);
            let x = vec![p[0], p[1], th];
            // World velocity into the obstacle (plus a sideways part), in the body frame.
            let speed = rng.range(0.8, 1.6);
            let side = rng.range(-0.4, 0.4);
            let vw = [
                -speed * phi.cos() - side * phi.sin(),
                -speed * phi.sin() + side * phi.cos(),
            ];
            let (s, co) = th.sin_cos();
            let u = vec![
                co * vw[0] + s * vw[1],
                -s * vw[0] + co * vw[1],
                rng.range(-1.0, 1.0),
            ];
            (x, u, samples)
        }
        Robot::Quad => {
            let d = rng.range(0.55, 0.9);
            let p = [1.5 + d * phi.cos(), 1.5 + d * phi.sin()];
            let speed = rng.range(0.3, 1.0);
            let x = vec![
                p[0],
                p[1],
                rng.range(-0.25, 0.25),
                -speed * phi.cos(),
                -speed * phi.sin(),
                rng.range(-0.5, 0.5),
            ];
            let hover = 0.5 * 9.81 / 2.0;
            let u = vec![hover + rng.range(-0.8, 0.8), hover + rng.range(-0.8, 0.8)];
            (x, u, samples)
        }
    }
}

fn u_at(f: &mut SafetyFilter, x: &[f64], un: &[f64], s: &[Vec<f64>]) -> Vec<f64> {
    let refs: Vec<&[f64]> = s.iter().map(|v| v.as_slice()).collect();
    f.step_with_samples(0.0, x, Some(un), &refs)
        .expect("step")
        .u
}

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

/// A `cbf` / `dr-cbf` filter on the unicycle with one obstacle `o`.
fn one_obstacle(kind: FilterKind, measure: Measure) -> SafetyFilter {
    let cfg = FilterConfig {
        kind,
        measure,
        n_samples: N,
        sampling: SampleRefresh::PerEpisode,
        gains: vec![Gains { k1: 1.0, k2: 1.0 }],
        objective: Objective::MinNorm,
        ..FilterConfig::default()
    };
    let model = Unicycle::new(UnicycleParams::symmetric(2.0, 3.0).unwrap());
    let o: Box<dyn Barrier> = Box::new(CircularObstacle::new("o", [1.5, 1.4], 0.5));
    SafetyFilter::new(cfg, Box::new(model), vec![o]).unwrap()
}

fn zeros() -> Vec<Vec<f64>> {
    vec![vec![0.0; N]]
}

fn sens_at(f: &mut SafetyFilter, x: &[f64], un: &[f64], s: &[Vec<f64>]) -> FilterSensitivity {
    u_at(f, x, un, s);
    f.sensitivity().expect("sensitivity")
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
            let mut f = filter(
                Robot::Unicycle,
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

#[test]
fn a_sensitivity_before_any_step_is_an_error() {
    let mut f = one_obstacle(FilterKind::Cbf, Measure::Worst);
    let e = f.sensitivity().unwrap_err();
    assert!(matches!(e, FilterError::Sensitivity(_)), "{e}");
}

#[test]
fn unfiltered_and_box_clamped_inputs_have_the_documented_derivative() {
    // kind = none: 1 inside the box, 0 where u_nom is clamped.
    let mut f = one_obstacle(FilterKind::None, Measure::Worst);
    let s = sens_at(&mut f, &[0.0, 0.0, 0.3], &[0.5, 5.0, -0.2], &zeros());
    assert!(s.flags.unfiltered && s.flags.box_active);
    let want = [1.0, 0.0, 1.0];
    for (i, wi) in want.iter().enumerate() {
        for j in 0..3 {
            let w = if i == j { *wi } else { 0.0 };
            assert_eq!(s.du_dunom[(i, j)], w, "({i}, {j})");
        }
    }
    assert!(s.du_dx.iter().all(|v| *v == 0.0) && s.du_dtheta.iter().all(|v| *v == 0.0));
    // A QP filter far from the obstacle with u_nom outside the box: the box row is
    // active and that input does not move.
    let mut f = one_obstacle(FilterKind::Cbf, Measure::Worst);
    let s = sens_at(&mut f, &[-2.0, -2.0, 0.3], &[-5.0, 0.4, 0.1], &zeros());
    assert!(s.flags.box_active && !s.flags.unfiltered);
    assert!(s.du_dunom[(0, 0)].abs() < 1e-14 && (s.du_dunom[(1, 1)] - 1.0).abs() < 1e-14);
    assert!(s.du_dx.row(0).iter().all(|v| v.abs() < 1e-14));
}

#[test]
fn a_weakly_active_row_is_differentiated_as_inactive_and_counted() {
    // cbf at p = (0.8, 1.4), θ = 0: ∇h = (1.4, 0, 0), g = I, b = −κh = 0.24, so
    // the row is 1.4 u_x ≤ 0.24; a nominal on it makes the row tight with dual 0.
    let mut f = one_obstacle(FilterKind::Cbf, Measure::Worst);
    let x = [0.8, 1.4, 0.0];
    let un = [0.24 / 1.4, 0.3, 0.1];
    let s = sens_at(&mut f, &x, &un, &zeros());
    assert!(s.flags.weakly_active_rows >= 1, "{:?}", s.flags);
    // One-sided: the derivative of loosening perturbations (u_nom,x decreasing).
    assert!((s.du_dunom[(0, 0)] - 1.0).abs() < 1e-12, "{}", s.du_dunom);
    let h = 1e-6;
    let u0 = u_at(&mut f, &x, &un, &zeros());
    let um = u_at(&mut f, &x, &[un[0] - h, un[1], un[2]], &zeros());
    let up = u_at(&mut f, &x, &[un[0] + h, un[1], un[2]], &zeros());
    assert!(((u0[0] - um[0]) / h - 1.0).abs() < 1e-6, "loosening side");
    assert!(
        ((up[0] - u0[0]) / h).abs() < 1e-6,
        "tightening side is clamped by the row"
    );
}

#[test]
fn relaxed_steps_and_tied_samples_are_flagged() {
    // Paper case 2 is infeasible almost everywhere: the relaxed QP answers.
    let mut f = filter(
        Robot::Unicycle,
        FilterKind::DrCbf,
        Measure::PaperCase2 {
            alpha: 0.9,
            lambda: 5.0,
            support: support(),
        },
        Objective::MinNorm,
        CbfMeasurement::NoiseFree,
    )
    .unwrap();
    let mut rng = Rng(9);
    let (x, un, s) = draw(Robot::Unicycle, &mut rng, 2);
    let sens = sens_at(&mut f, &x, &un, &s);
    assert!(
        sens.flags.relaxed && !sens.flags.fallback,
        "{:?}",
        sens.flags
    );
    // Tied samples: the CVaR's VaR is not unique.
    let mut f = one_obstacle(FilterKind::DrCbf, Measure::Cvar { alpha: 0.9 });
    let sens = sens_at(&mut f, &[0.8, 1.4, 0.0], &[1.0, 0.0, 0.0], &zeros());
    assert!(sens.flags.nonunique_var, "{:?}", sens.flags);
    assert!(sens.du_dx.iter().all(|v| v.is_finite()));
}

#[test]
fn theta_has_documented_names_and_a_checked_setter() {
    let mut f = filter(
        Robot::Unicycle,
        FilterKind::DrCbf,
        Measure::WassersteinBall {
            alpha: 0.9,
            epsilon: 0.02,
            support: None,
        },
        clf(Robot::Unicycle),
        CbfMeasurement::NoiseFree,
    )
    .unwrap();
    let names = f.parameter_names();
    let want = [
        "epsilon",
        "k1[o]",
        "k1[p]",
        "o.centre.x",
        "o.centre.y",
        "o.radius",
        "p.centre.x",
        "p.centre.y",
        "p.radius",
        "q_u[0]",
        "q_u[1]",
        "q_u[2]",
        "q_delta",
        "rate",
        "slack_penalty",
    ];
    assert_eq!(names, want);
    let theta = f.parameters();
    assert_eq!(theta[0], 0.02);
    assert_eq!(theta[5], 0.5);
    let refused = |f: &mut SafetyFilter, k: usize, v: f64| {
        let mut t = theta.clone();
        t[k] = v;
        match f.set_parameters(&t) {
            Err(FilterError::InvalidParameter { index, name, .. }) => {
                assert_eq!(index, k);
                assert_eq!(name, want[k]);
            }
            other => panic!("θ[{k}] = {v}: {other:?}"),
        }
        assert_eq!(f.parameters(), theta, "all or nothing");
    };
    refused(&mut f, 0, -0.1);
    refused(&mut f, 1, 0.0);
    refused(&mut f, 5, 0.0);
    refused(&mut f, 8, -1.0);
    refused(&mut f, 3, f64::NAN);
    refused(&mut f, 13, f64::INFINITY);
    assert!(matches!(
        f.set_parameters(&theta[..3]),
        Err(FilterError::InvalidParameter { index: 3, .. })
    ));
    let mut t = theta.clone();
    t[5] = 0.6;
    f.set_parameters(&t).unwrap();
    assert_eq!(f.parameters()[5], 0.6);
}

#[test]
fn a_sensitivity_changes_no_bit_of_the_next_steps() {
    let make = || {
        filter(
            Robot::Unicycle,
            FilterKind::DrCbf,
            Measure::Cvar { alpha: 0.9 },
            clf(Robot::Unicycle),
            CbfMeasurement::NoiseFree,
        )
        .unwrap()
    };
    let (mut a, mut b) = (make(), make());
    let mut x = vec![0.6, 0.7, 0.2];
    for k in 0..40 {
        let t = 0.01 * k as f64;
        let ua = a.step(t, &x, None).unwrap();
        let ub = b.step(t, &x, None).unwrap();
        let _ = b.sensitivity().unwrap();
        assert_eq!(
            ua.u.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            ub.u.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            "step {k}"
        );
        assert_eq!(
            format!("{:?}", ua.diagnostics.obstacles),
            format!("{:?}", ub.diagnostics.obstacles)
        );
        let (s, c) = x[2].sin_cos();
        x[0] += 0.05 * (c * ua.u[0] - s * ua.u[1]);
        x[1] += 0.05 * (s * ua.u[0] + c * ua.u[1]);
        x[2] += 0.05 * ua.u[2];
    }
}

#[test]
fn the_sensitivity_does_not_allocate_after_the_first_call() {
    let ball = Measure::WassersteinBall {
        alpha: 0.9,
        epsilon: 0.02,
        support: None,
    };
    for (robot, kind, measure) in [
        (Robot::Unicycle, FilterKind::Cbf, Measure::Worst),
        (Robot::Unicycle, FilterKind::DrCbf, Measure::Worst),
        (Robot::Unicycle, FilterKind::DrCbf, ball),
        (Robot::Unicycle, FilterKind::None, Measure::Worst),
        (
            Robot::Quad,
            FilterKind::HoDrCbfExact,
            Measure::Cvar { alpha: 0.9 },
        ),
        (Robot::Quad, FilterKind::HoDrCbfApprox, Measure::Worst),
    ] {
        for objective in [Objective::MinNorm, clf(robot)] {
            let mut f = filter(
                robot,
                kind,
                measure,
                objective.clone(),
                CbfMeasurement::NoiseFree,
            )
            .unwrap();
            let mut rng = Rng(21);
            let mut sens = FilterSensitivity::default();
            let mut allocs = 0;
            let n_obs = f.barriers().len();
            for k in 0..6 {
                let (x, un, s) = draw(robot, &mut rng, n_obs);
                u_at(&mut f, &x, &un, &s);
                let (r, a) = count(|| f.sensitivity_into(&mut sens));
                r.unwrap();
                if k > 0 {
                    allocs += a;
                }
            }
            assert_eq!(allocs, 0, "{robot:?} {kind:?} {measure:?} {objective:?}");
        }
    }
}
