//! One full control step (sampling + risk + gradient + QP) of each filter, on the
//! analytic models, at N_s ∈ {10, 100, 1000}. Criterion reports the median; a second
//! pass times 5 000 single steps per case (fewer when they take over 10 s) for the p50/p99 table written to
//! `target/drcbf-bench/filter-latency.md` (what `scripts/bench-filter` puts in `docs/results.md`).
//! With MuJoCo, also the arm from its MJCF: 1 and 10 circle rows on its site beside 10
//! geometry rows (`GeomDistance`).

use std::time::{Duration, Instant};

use criterion::{criterion_group, Criterion};
use drcbf::barrier::{Barrier, BarrierSpec};
use drcbf::dynamics::{PlanarQuadcopter, QuadcopterParams, Unicycle, UnicycleParams};
use drcbf::filter::{FilterConfig, FilterKind, Gains, Objective, QpSolver, SafetyFilter};
use drcbf::risk::{Measure, Support};

fn dubins_filter(
    kind: FilterKind,
    measure: Measure,
    n: usize,
    qp_solver: QpSolver,
) -> SafetyFilter {
    let model = Unicycle::new(UnicycleParams::symmetric(2.0, 3.0).expect("params"));
    let barriers: Vec<Box<dyn Barrier>> = vec![BarrierSpec::Circle {
        name: "obstacle_0".into(),
        centre: [1.55, 1.45],
        radius: 0.5,
    }
    .build()
    .expect("barrier")];
    let cfg = FilterConfig {
        kind,
        measure,
        n_samples: n,
        gains: vec![Gains { k1: 1.0, k2: 1.0 }],
        objective: Objective::Clf {
            goal: vec![3.0, 3.0, 0.0],
            q_u: vec![1.0, 1.0, 1.0],
            q_delta: 1000.0,
            rate: 1.0,
        },
        qp_solver,
        ..FilterConfig::default()
    };
    SafetyFilter::new(cfg, Box::new(model), barriers).expect("filter")
}

fn quad_filter(kind: FilterKind, measure: Measure, n: usize, qp_solver: QpSolver) -> SafetyFilter {
    let p = QuadcopterParams::new(0.5, 0.004, 0.15, 9.81, 6.0).expect("params");
    let model = PlanarQuadcopter::new(p);
    let barriers: Vec<Box<dyn Barrier>> = (0..4)
        .map(|i| {
            let a = std::f64::consts::FRAC_PI_4 + i as f64 * std::f64::consts::FRAC_PI_2;
            BarrierSpec::Circle {
                name: format!("obstacle_{i}"),
                centre: [1.6 * a.cos(), 2.0 + 1.6 * a.sin()],
                radius: 0.3,
            }
            .build()
            .expect("barrier")
        })
        .collect();
    let cfg = FilterConfig {
        kind,
        measure,
        n_samples: n,
        gains: vec![Gains { k1: 6.0, k2: 2.0 }],
        objective: Objective::MinNorm,
        qp_solver,
        ..FilterConfig::default()
    };
    SafetyFilter::new(cfg, Box::new(model), barriers).expect("filter")
}

/// The quadcopter's ho-dr-cbf step on the shipped MJCF: its hand-written model (the
/// parameters read from the file) or the model MuJoCo derives from it.
#[cfg(feature = "mujoco")]
fn quad_mjcf_filter(derived: bool) -> SafetyFilter {
    use drcbf::dynamics::ControlAffine;
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/models/planar_quadcopter.xml");
    let model: Box<dyn ControlAffine + Send + Sync> = if derived {
        Box::new(drcbf::sim::MjcfModel::from_path(path).expect("derived model"))
    } else {
        let shared = drcbf::sim::ModelLoader::path(path)
            .kind(drcbf::sim::Robot::PlanarQuadcopter)
            .build()
            .expect("model");
        Box::new(shared.analytic_model().expect("analytic model"))
    };
    let barriers: Vec<Box<dyn Barrier>> = vec![BarrierSpec::Circle {
        name: "obstacle_0".into(),
        centre: [1.2, 2.8],
        radius: 0.4,
    }
    .build()
    .expect("barrier")];
    let cfg = FilterConfig {
        kind: FilterKind::HoDrCbfExact,
        measure: Measure::Worst,
        n_samples: 100,
        gains: vec![Gains { k1: 6.0, k2: 2.0 }],
        objective: Objective::MinNorm,
        ..FilterConfig::default()
    };
    SafetyFilter::new(cfg, model, barriers).expect("filter")
}

/// The two-link arm with colliding links (`models/arm_links.xml`), ho-dr-cbf at
/// N = 100: `rows` circles on the end-effector site (`SiteDisc`) or `rows` geometry
/// barriers (`GeomDistance`, every arm geom against one sphere each, so 3 MuJoCo
/// distance calls a row).
#[cfg(feature = "mujoco")]
fn arm_mjcf_filter(rows: usize, geometry: bool) -> SafetyFilter {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/models/arm_links.xml");
    let xml = std::fs::read_to_string(path).expect("arm_links.xml");
    let centre = |i: usize| {
        let a = -1.2 + 0.3 * i as f64;
        [1.3 * a.cos(), 1.3 * a.sin()]
    };
    let spheres: String = (0..rows)
        .map(|i| {
            let c = centre(i);
            format!(
                r#"<geom name="ball_{i}" type="sphere" size="0.06" pos="{} {} 0"/>"#,
                c[0], c[1]
            )
        })
        .collect();
    let xml = xml.replace("</worldbody>", &format!("{spheres}</worldbody>"));
    let model = drcbf::sim::MjcfModel::from_xml(&xml, "arm_links").expect("derived model");
    let barriers: Vec<Box<dyn Barrier>> = (0..rows)
        .map(|i| -> Box<dyn Barrier> {
            let name = format!("ball_{i}");
            if geometry {
                Box::new(
                    drcbf::sim::GeomDistance::new(
                        &model,
                        &name,
                        &drcbf::sim::RobotGeomSet::All,
                        &name,
                        0.02,
                    )
                    .expect("geometry barrier"),
                )
            } else {
                Box::new(
                    drcbf::sim::SiteDisc::new(&model, &name, "ee", centre(i), 0.11)
                        .expect("site disc"),
                )
            }
        })
        .collect();
    let cfg = FilterConfig {
        kind: FilterKind::HoDrCbfExact,
        measure: Measure::WassersteinBall {
            alpha: 0.95,
            epsilon: 0.001,
            support: None,
        },
        n_samples: 100,
        gains: vec![Gains { k1: 3.0, k2: 3.0 }],
        objective: Objective::MinNorm,
        ..FilterConfig::default()
    };
    SafetyFilter::new(cfg, Box::new(model), barriers).expect("filter")
}

struct Case {
    name: String,
    filter: SafetyFilter,
    x: Vec<f64>,
    u_nom: Option<Vec<f64>>,
}

fn cases() -> Vec<Case> {
    let ball = Measure::WassersteinBall {
        alpha: 0.95,
        epsilon: 0.01,
        support: Some(Support { lo: -0.5, hi: 0.5 }),
    };
    let mut out = Vec::new();
    // A state near the obstacle, where the barrier row is active.
    let xd = vec![0.95, 0.85, 0.7];
    for n in [10usize, 100, 1000] {
        for (label, kind, m) in [
            ("cbf", FilterKind::Cbf, Measure::Worst),
            ("dr-cbf/worst", FilterKind::DrCbf, Measure::Worst),
            (
                "dr-cbf/cvar",
                FilterKind::DrCbf,
                Measure::Cvar { alpha: 0.95 },
            ),
            ("dr-cbf/wasserstein-ball", FilterKind::DrCbf, ball),
            (
                "cvar-cbc",
                FilterKind::CvarCbc,
                Measure::Cvar { alpha: 0.95 },
            ),
            // The field's baselines on the same rows.
            (
                "dr-cbf/gaussian",
                FilterKind::DrCbf,
                Measure::Gaussian { alpha: 0.95 },
            ),
            (
                "dr-cbf/moment",
                FilterKind::DrCbf,
                Measure::Moment { alpha: 0.95 },
            ),
            (
                "dr-cbf/conformal",
                FilterKind::DrCbf,
                Measure::Conformal { alpha: 0.95 },
            ),
            (
                "dr-cbf/sample-var",
                FilterKind::DrCbf,
                Measure::SampleVar {
                    alpha: 0.95,
                    delta: 0.05,
                },
            ),
        ] {
            // The order statistics need N ≥ 19 (conformal) and 59 (sample-var).
            if drcbf::risk::baselines::min_samples(&m).is_some_and(|k| n < k) {
                continue;
            }
            out.push(Case {
                name: format!("dubins/{label}/N={n}"),
                filter: dubins_filter(kind, m, n, QpSolver::ActiveSet),
                x: xd.clone(),
                u_nom: None,
            });
        }
        let xq = vec![1.0, 3.0, 0.05, -0.4, 0.6, 0.0];
        for (label, kind) in [
            ("ho-dr-cbf", FilterKind::HoDrCbfExact),
            ("ho-dr-cbf-approx", FilterKind::HoDrCbfApprox),
        ] {
            out.push(Case {
                name: format!("quadcopter/{label}/N={n}"),
                filter: quad_filter(kind, Measure::Worst, n, QpSolver::ActiveSet),
                x: xq.clone(),
                u_nom: Some(vec![2.5, 2.4]),
            });
        }
    }
    // The high-order filter on the baselines (quadcopter, N = 100).
    let xq = vec![1.0, 3.0, 0.05, -0.4, 0.6, 0.0];
    for (label, m) in [
        ("gaussian", Measure::Gaussian { alpha: 0.95 }),
        ("moment", Measure::Moment { alpha: 0.95 }),
        ("conformal", Measure::Conformal { alpha: 0.95 }),
        (
            "sample-var",
            Measure::SampleVar {
                alpha: 0.95,
                delta: 0.05,
            },
        ),
    ] {
        out.push(Case {
            name: format!("quadcopter/ho-dr-cbf/{label}/N=100"),
            filter: quad_filter(FilterKind::HoDrCbfExact, m, 100, QpSolver::ActiveSet),
            x: xq.clone(),
            u_nom: Some(vec![2.5, 2.4]),
        });
    }
    // The DR-CBF step at N = 10⁴ (the CVaR by O(N) selection, not a sort).
    out.push(Case {
        name: "dubins/dr-cbf/wasserstein-ball/N=10000".into(),
        filter: dubins_filter(FilterKind::DrCbf, ball, 10_000, QpSolver::ActiveSet),
        x: xd.clone(),
        u_nom: None,
    });
    // cvar-cbc with every QP on Clarabel (the reference and fallback of the exact
    // cutting-plane solver).
    out.push(Case {
        name: "dubins/cvar-cbc/N=100 (QP on Clarabel)".into(),
        filter: dubins_filter(
            FilterKind::CvarCbc,
            Measure::Cvar { alpha: 0.95 },
            100,
            QpSolver::Clarabel,
        ),
        x: xd.clone(),
        u_nom: None,
    });
    // The same steps with every QP on Clarabel (the reference solver).
    out.push(Case {
        name: "dubins/dr-cbf/wasserstein-ball/N=100 (QP on Clarabel)".into(),
        filter: dubins_filter(FilterKind::DrCbf, ball, 100, QpSolver::Clarabel),
        x: xd.clone(),
        u_nom: None,
    });
    // The same step with the model MuJoCo derives from the MJCF, beside the
    // hand-written model of the same file.
    #[cfg(feature = "mujoco")]
    for (label, derived) in [("hand-written", false), ("derived from the MJCF", true)] {
        out.push(Case {
            name: format!("quadcopter MJCF/ho-dr-cbf/N=100 ({label} model)"),
            filter: quad_mjcf_filter(derived),
            x: vec![1.0, 3.0, 0.05, -0.4, 0.6, 0.0],
            u_nom: Some(vec![2.5, 2.4]),
        });
    }
    // The arm from its MJCF: circles on its end-effector site beside geometry
    // barriers (MuJoCo's signed distance of every arm geom to each obstacle).
    #[cfg(feature = "mujoco")]
    for (label, rows, geometry) in [
        ("1 circle row on the site", 1, false),
        ("10 circle rows on the site", 10, false),
        ("10 geometry rows, 3 arm geoms each", 10, true),
    ] {
        out.push(Case {
            name: format!("arm MJCF/ho-dr-cbf/wasserstein-ball/N=100 ({label})"),
            filter: arm_mjcf_filter(rows, geometry),
            x: vec![-0.2, 1.0, 0.3, -0.2],
            u_nom: Some(vec![0.5, -0.2]),
        });
    }
    out.push(Case {
        name: "quadcopter/ho-dr-cbf/N=100 (QP on Clarabel)".into(),
        filter: quad_filter(
            FilterKind::HoDrCbfExact,
            Measure::Worst,
            100,
            QpSolver::Clarabel,
        ),
        x: vec![1.0, 3.0, 0.05, -0.4, 0.6, 0.0],
        u_nom: Some(vec![2.5, 2.4]),
    });
    out
}

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("filter_step");
    group
        .measurement_time(Duration::from_secs(2))
        .sample_size(30);
    for mut case in cases() {
        let x = case.x.clone();
        let u = case.u_nom.clone();
        group.bench_function(&case.name, |b| {
            b.iter(|| case.filter.step(0.0, &x, u.as_deref()).expect("step"))
        });
    }
    group.finish();
}

fn latency_table() {
    let mut rows =
        String::from("| case | steps | p50 [µs] | p99 [µs] | QP share of p50 | QP solved by |\n|---|---:|---:|---:|---:|---|\n");
    let mut p50s = std::collections::BTreeMap::new();
    for mut case in cases() {
        let x = case.x.clone();
        let u = case.u_nom.clone();
        for _ in 0..200 {
            let _ = case.filter.step(0.0, &x, u.as_deref());
        }
        let mut t = Vec::with_capacity(5000);
        let mut qp = Vec::with_capacity(5000);
        let mut by = std::collections::BTreeSet::new();
        // 5 000 steps, or as many as fit in 10 s (the N_s-row QPs of cvar-cbc).
        let budget = Instant::now();
        for k in 0..5000 {
            if k >= 100 && budget.elapsed() > Duration::from_secs(10) {
                break;
            }
            let t0 = Instant::now();
            let out = case.filter.step(0.0, &x, u.as_deref()).expect("step");
            t.push(t0.elapsed().as_secs_f64() * 1e6);
            qp.push(out.diagnostics.qp_time.as_secs_f64() * 1e6);
            if let Some(s) = out.diagnostics.qp_solver {
                by.insert(s.name());
            }
        }
        t.sort_by(f64::total_cmp);
        qp.sort_by(f64::total_cmp);
        let p50 = drcbf::stats::quantile(&t, 0.5);
        let p99 = drcbf::stats::quantile(&t, 0.99);
        p50s.insert(case.name.clone(), p50);
        rows.push_str(&format!(
            "| {} | {} | {:.1} | {:.1} | {:.0}% | {} |\n",
            case.name,
            t.len(),
            p50,
            p99,
            100.0 * drcbf::stats::quantile(&qp, 0.5) / p50,
            by.into_iter().collect::<Vec<_>>().join(", ")
        ));
    }
    // The exact cvar-cbc step against the dr-cbf step of the same run.
    let get = |k: &str| p50s.get(k).copied().unwrap_or(f64::NAN);
    let cbc = get("dubins/cvar-cbc/N=100");
    rows.push_str(&format!(
        "\ncvar-cbc at N = 100: {cbc:.1} µs p50, {:.1}× the dr-cbf/cvar step and {:.1}× the dr-cbf/wasserstein-ball step (Clarabel on the same QP: {:.1} µs); at N = 1000: {:.1} µs. dr-cbf/wasserstein-ball at N = 10 000: {:.1} µs.\n",
        cbc / get("dubins/dr-cbf/cvar/N=100"),
        cbc / get("dubins/dr-cbf/wasserstein-ball/N=100"),
        get("dubins/cvar-cbc/N=100 (QP on Clarabel)"),
        get("dubins/cvar-cbc/N=1000"),
        get("dubins/dr-cbf/wasserstein-ball/N=10000"),
    ));
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("target/drcbf-bench");
    let _ = std::fs::create_dir_all(&dir);
    let _ = std::fs::write(dir.join("filter-latency.md"), &rows);
    println!("{rows}");
}

criterion_group!(benches, bench);

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
    latency_table();
}
