//! Second-order terms of the risk inside the filter, the penalised form's λ on the
//! paper's noise variable, and the (distributionally robust) CVaR of the barrier
//! condition (`cvar-cbc`).

use drcbf_core::barrier::{Barrier, BarrierSpec, NoiseEntry};
use drcbf_core::dynamics::{
    ControlAffine, PlanarQuadcopter, QuadcopterParams, Unicycle, UnicycleParams,
};
use drcbf_core::filter::{FilterConfig, FilterKind, Gains, Objective, SafetyFilter, SampleRefresh};
use drcbf_core::noise::Noise;
use drcbf_core::risk::{self, Measure, RiskInput, Support};
use nalgebra::DVector;

fn unicycle() -> Unicycle {
    Unicycle::new(UnicycleParams::symmetric(2.0, 3.0).unwrap())
}

fn circle() -> Box<dyn Barrier> {
    BarrierSpec::Circle {
        name: "o".into(),
        centre: [1.55, 1.45],
        radius: 0.5,
    }
    .build()
    .unwrap()
}

fn rim() -> Box<dyn Barrier> {
    BarrierSpec::NoisyRim {
        name: "rim".into(),
        centre: [1.55, 1.45],
        radius: 0.5,
        sigma0: 0.05,
        sigma1: 0.3,
        band: 0.4,
    }
    .build()
    .unwrap()
}

fn centre() -> Box<dyn Barrier> {
    BarrierSpec::UncertainCentre {
        name: "c".into(),
        centre: [1.55, 1.45],
        radius: 0.5,
    }
    .build()
    .unwrap()
}

fn filter(barrier: Box<dyn Barrier>, measure: Measure, std: f64) -> SafetyFilter {
    let cfg = FilterConfig {
        kind: FilterKind::DrCbf,
        measure,
        n_samples: 60,
        sampling: SampleRefresh::PerEpisode,
        noise: Noise::Gaussian { mean: 0.0, std },
        objective: Objective::MinNorm,
        seed: 11,
        ..FilterConfig::default()
    };
    SafetyFilter::new(cfg, Box::new(unicycle()), vec![barrier]).unwrap()
}

/// Worst errors of the gradient from `risk_at` against central differences of R,
/// and of its Hessian against central differences of its gradient, each relative
/// to `1 + |fd|`.
fn fd_errors(f: &mut SafetyFilter, x: &[f64]) -> (f64, f64) {
    let (_, g, h) = f.risk_at(0, x).unwrap();
    let eps = 1e-6;
    let (mut worst_g, mut worst_h): (f64, f64) = (0.0, 0.0);
    for i in 0..x.len() {
        let (mut xp, mut xm) = (x.to_vec(), x.to_vec());
        xp[i] += eps;
        xm[i] -= eps;
        let (rp, gp, _) = f.risk_at(0, &xp).unwrap();
        let (rm, gm, _) = f.risk_at(0, &xm).unwrap();
        let fd = (rp - rm) / (2.0 * eps);
        worst_g = worst_g.max((fd - g[i]).abs() / (1.0 + fd.abs()));
        for r in 0..x.len() {
            let fd = (gp[r] - gm[r]) / (2.0 * eps);
            worst_h = worst_h.max((fd - h[(r, i)]).abs() / (1.0 + fd.abs()));
        }
    }
    (worst_g, worst_h)
}

/// σ of the rim at `x`.
fn sigma_at(x: &[f64]) -> f64 {
    match rim().noise_entry(x) {
        NoiseEntry::Scaled { sigma, .. } => sigma,
        other => panic!("{other:?}"),
    }
}

#[test]
fn risk_hessian_includes_support_radius_and_penalty_terms() {
    let sup = Support { lo: -0.5, hi: 0.5 };
    // A state near the rim, where σ(x) and its curvature are large.
    let x = [1.1, 1.2, 0.3];
    let s = sigma_at(&x);
    assert!(s > 0.2, "σ = {s}");
    let ball = |epsilon, support| Measure::WassersteinBall {
        alpha: 0.95,
        epsilon,
        support,
    };
    let pen = |lambda| Measure::WassersteinPenalty {
        alpha: 0.95,
        lambda,
        support: sup,
    };
    let case2 = Measure::PaperCase2 {
        alpha: 0.95,
        lambda: 0.5,
        support: sup,
    };
    // (barrier, measure, noise std, what is active)
    let cases: Vec<(&str, Box<dyn Barrier>, Measure, f64)> = vec![
        ("circle worst", circle(), Measure::Worst, 0.1),
        ("circle ball uncapped", circle(), ball(0.05, None), 0.1),
        ("circle ball capped", circle(), ball(0.05, Some(sup)), 0.1),
        ("circle penalty λ=0.5", circle(), pen(0.5), 0.1),
        ("circle case 2", circle(), case2, 0.1),
        ("rim cvar", rim(), Measure::Cvar { alpha: 0.95 }, 0.3),
        (
            "rim ball uncapped (radius σε)",
            rim(),
            ball(0.05, None),
            0.3,
        ),
        (
            "rim ball capped (σ ξ_hi)",
            rim(),
            ball(0.05, Some(sup)),
            0.3,
        ),
        ("rim penalty λ=0.5 (λ/σ > 1)", rim(), pen(0.5), 0.1),
        ("rim penalty λ=0.1 (λ/σ < 1)", rim(), pen(0.1), 0.1),
        ("rim case 2 λ=0.5 (λ/σ > 1)", rim(), case2, 0.1),
        (
            "rim case 2 λ=0.1 (λ/σ < 1)",
            rim(),
            Measure::PaperCase2 {
                alpha: 0.95,
                lambda: 0.1,
                support: sup,
            },
            0.1,
        ),
        // The field's baselines: the moment forms weigh every sample (additive,
        // scaled, and the uncertain centre's general h, where their spread term
        // enters the Hessian), the order statistics one.
        (
            "circle gaussian",
            circle(),
            Measure::Gaussian { alpha: 0.95 },
            0.1,
        ),
        (
            "circle moment",
            circle(),
            Measure::Moment { alpha: 0.95 },
            0.1,
        ),
        (
            "rim gaussian (scaled)",
            rim(),
            Measure::Gaussian { alpha: 0.95 },
            0.3,
        ),
        (
            "rim moment (scaled)",
            rim(),
            Measure::Moment { alpha: 0.9 },
            0.3,
        ),
        (
            "circle conformal",
            circle(),
            Measure::Conformal { alpha: 0.9 },
            0.1,
        ),
        (
            "rim sample-var",
            rim(),
            Measure::SampleVar {
                alpha: 0.9,
                delta: 0.05,
            },
            0.3,
        ),
        (
            "uncertain centre gaussian (general h)",
            centre(),
            Measure::Gaussian { alpha: 0.95 },
            0.1,
        ),
        (
            "uncertain centre moment (general h)",
            centre(),
            Measure::Moment { alpha: 0.9 },
            0.1,
        ),
    ];
    // Central differences with step 1e-6 of values exact to ~1e-15 leave ~1e-9 of
    // rounding; 1e-5 still catches each missing term (without the λ term the rim's
    // penalty gradient is off by ~1e-2, without the support terms the capped
    // Hessian by 2).
    let mut failed = vec![];
    for (name, b, m, std) in cases {
        let mut f = filter(b, m, std);
        let (eg, eh) = fd_errors(&mut f, &x);
        println!(
            "{name}: worst rel. error, gradient vs FD of R {eg:.2e}, Hessian vs FD of ∇R {eh:.2e}"
        );
        if eg >= 1e-5 || eh >= 1e-5 {
            failed.push(format!("{name}: {eg:.2e} / {eh:.2e}"));
        }
    }
    assert!(failed.is_empty(), "{failed:?}");
}

#[test]
fn capped_ball_and_penalty_regimes_are_the_ones_tested() {
    // The capped ball is R = h₀ + σ ξ_hi and the penalty with λ < σ is
    // R = h₀ + σ ξ_hi + CVaR(−λ(ξ_hi − ξ_m)): the states above exercise the cap and
    // the λ term, not just the sample sum.
    let sup = Support { lo: -0.5, hi: 0.5 };
    let x = [1.1, 1.2, 0.3];
    let s = sigma_at(&x);
    let h0 = rim().value(&x, &[0.0]);
    let mut f = filter(
        rim(),
        Measure::WassersteinBall {
            alpha: 0.95,
            epsilon: 0.05,
            support: Some(sup),
        },
        0.3,
    );
    let (r, _, _) = f.risk_at(0, &x).unwrap();
    assert!(
        (r - (h0 + s * sup.hi)).abs() < 1e-12,
        "{r} vs {}",
        h0 + s * sup.hi
    );
    let mut f = filter(
        circle(),
        Measure::WassersteinBall {
            alpha: 0.95,
            epsilon: 0.05,
            support: Some(sup),
        },
        0.1,
    );
    let (r, _, h) = f.risk_at(0, &x).unwrap();
    let h0c = circle().value(&x, &[0.0]);
    assert!((r - (h0c + 0.5)).abs() < 1e-12);
    // ∇²R = ∇²h = −2 I on the position block, not 0 (all π are 0 on the cap).
    assert!((h[(0, 0)] + 2.0).abs() < 1e-12 && (h[(1, 1)] + 2.0).abs() < 1e-12);
}

/// `min_η η + K mean_m sup_{ξ ∈ [lo, hi]} [(a + b ξ − η)₊ − λ|ξ − ξ_m|]` by brute
/// force: the inner sup on a fine grid (plus ξ_m and the bounds), the outer min by
/// ternary search (the objective is convex in η).
fn paper_penalised(a: f64, b: f64, xi: &[f64], lambda: f64, alpha: f64, sup: Support) -> f64 {
    let k = 1.0 / (1.0 - alpha);
    let grid: Vec<f64> = (0..=4000)
        .map(|i| sup.lo + (sup.hi - sup.lo) * i as f64 / 4000.0)
        .collect();
    let obj = |eta: f64| {
        let mean: f64 = xi
            .iter()
            .map(|&xm| {
                grid.iter()
                    .chain([xm, sup.lo, sup.hi].iter())
                    .map(|&w| (a + b * w - eta).max(0.0) - lambda * (w - xm).abs())
                    .fold(f64::NEG_INFINITY, f64::max)
            })
            .sum::<f64>()
            / xi.len() as f64;
        eta + k * mean
    };
    let (mut lo, mut hi) = (a - 10.0 * b.abs() - 1.0, a + 10.0 * b.abs() + 1.0);
    for _ in 0..300 {
        let m1 = lo + (hi - lo) / 3.0;
        let m2 = hi - (hi - lo) / 3.0;
        if obj(m1) < obj(m2) {
            hi = m2;
        } else {
            lo = m1;
        }
    }
    obj(0.5 * (lo + hi))
}

#[test]
fn penalised_form_penalises_the_noise_variable_not_its_scaled_image() {
    let sup = Support { lo: -0.5, hi: 0.5 };
    let x = [1.1, 1.2, 0.3];
    let s = sigma_at(&x);
    for lambda in [0.05, 0.1, 0.2, 0.5, 1.0] {
        let mut f = filter(
            rim(),
            Measure::WassersteinPenalty {
                alpha: 0.9,
                lambda,
                support: sup,
            },
            0.2,
        );
        let (r, _, _) = f.risk_at(0, &x).unwrap();
        let xi: Vec<f64> = f.samples(0).to_vec();
        let h0 = rim().value(&x, &[0.0]);
        let want = paper_penalised(h0, s, &xi, lambda, 0.9, sup);
        println!("rim, σ = {s:.3}, λ = {lambda}: filter {r:.9} vs paper's form {want:.9}");
        assert!((r - want).abs() < 1e-6, "λ = {lambda}: {r} vs {want}");
    }
}

fn quad() -> PlanarQuadcopter {
    PlanarQuadcopter::new(QuadcopterParams::new(0.5, 0.004, 0.15, 9.81, 6.0).unwrap())
}

#[test]
fn approximate_high_order_penalty_is_the_papers_form_of_psi_in_w() {
    // ψ_m = ψ₀ + κ₁ w_m: the paper's penalty is λ|w − w_m|, i.e. λ/κ₁ on ψ's scale.
    let sup = Support { lo: -0.5, hi: 0.5 };
    let k1 = 6.0;
    let obstacle = BarrierSpec::Circle {
        name: "o".into(),
        centre: [1.1, 3.1],
        radius: 0.3,
    };
    let x = [1.0, 3.0, 0.05, -0.4, 0.6, 0.0];
    for lambda in [0.5, 1.0, 3.0, 8.0] {
        let cfg = FilterConfig {
            kind: FilterKind::HoDrCbfApprox,
            measure: Measure::WassersteinPenalty {
                alpha: 0.9,
                lambda,
                support: sup,
            },
            n_samples: 40,
            sampling: SampleRefresh::PerEpisode,
            gains: vec![Gains { k1, k2: 2.0 }],
            objective: Objective::MinNorm,
            seed: 3,
            ..FilterConfig::default()
        };
        let mut f =
            SafetyFilter::new(cfg, Box::new(quad()), vec![obstacle.build().unwrap()]).unwrap();
        let out = f.step(0.0, &x, Some(&[2.5, 2.5])).unwrap();
        let row = out.diagnostics.obstacles[0].row_value.unwrap();
        let b = obstacle.build().unwrap();
        let mut g = vec![0.0; 6];
        b.gradient(&x, &[0.0], &mut g);
        let fx = quad().f(&DVector::from_column_slice(&x));
        let psi0 = DVector::from_vec(g).dot(&fx) + k1 * b.value(&x, &[0.0]);
        let w: Vec<f64> = f.samples(0).to_vec();
        let want = paper_penalised(psi0, k1, &w, lambda, 0.9, sup);
        println!("approx, κ₁ = {k1}, λ = {lambda}: ρ(ψ) {row:.9} vs paper's form {want:.9}");
        assert!((row - want).abs() < 1e-6, "λ = {lambda}: {row} vs {want}");
    }
}

fn dubins_cbc(measure: Measure, barrier: Box<dyn Barrier>) -> Result<SafetyFilter, String> {
    let cfg = FilterConfig {
        kind: FilterKind::CvarCbc,
        measure,
        n_samples: 30,
        gains: vec![Gains { k1: 1.0, k2: 1.0 }],
        objective: Objective::Clf {
            goal: vec![3.0, 3.0, 0.0],
            q_u: vec![1.0, 1.0, 1.0],
            q_delta: 1000.0,
            rate: 1.0,
        },
        seed: 7,
        ..FilterConfig::default()
    };
    SafetyFilter::new(cfg, Box::new(unicycle()), vec![barrier]).map_err(|e| e.to_string())
}

#[test]
fn cvar_cbc_needs_an_alpha_and_additive_noise_for_its_robust_variant() {
    for m in [Measure::Worst, Measure::Mean] {
        let e = dubins_cbc(m, circle()).unwrap_err();
        assert!(e.contains("cvar-cbc") && e.contains("measure"), "{e}");
    }
    let ball = Measure::WassersteinBall {
        alpha: 0.9,
        epsilon: 0.02,
        support: None,
    };
    let e = dubins_cbc(ball, rim()).unwrap_err();
    assert!(e.contains("additive"), "{e}");
    assert!(dubins_cbc(ball, circle()).is_ok());
}

#[test]
fn robust_cvar_cbc_row_is_the_worst_case_cvar_of_the_condition_over_the_ball() {
    // The applied input's condition values cond_m = ∇h·ẋ + κ h_m, scored by the risk
    // layer's Wasserstein-ball program (noise κ w_m, support κ·[lo, hi], radius κε),
    // must be ≤ 0 and equal the filter's reported robust condition.
    let sup = Support { lo: -0.5, hi: 0.5 };
    let model = unicycle();
    for (epsilon, support) in [(0.01, None), (0.02, Some(sup)), (0.1, Some(sup))] {
        let m = Measure::WassersteinBall {
            alpha: 0.9,
            epsilon,
            support,
        };
        let mut f = dubins_cbc(m, circle()).unwrap();
        let mut plain = dubins_cbc(Measure::Cvar { alpha: 0.9 }, circle()).unwrap();
        let mut x = DVector::from_vec(vec![0.0, 0.0, 0.0]);
        let mut xp = x.clone();
        let (mut clear, mut clear_plain) = (f64::INFINITY, f64::INFINITY);
        let mut checked = 0;
        for k in 0..700 {
            let xs: Vec<f64> = x.iter().copied().collect();
            let out = f.step(k as f64 * 0.01, &xs, None).unwrap();
            let d = &out.diagnostics.obstacles[0];
            assert!(
                d.condition <= 1e-6,
                "ε = {epsilon}, step {k}: {}",
                d.condition
            );
            if k % 50 == 0 {
                let b = circle();
                let mut g = vec![0.0; 3];
                b.gradient(&xs, &[0.0], &mut g);
                let xdot = model.f(&x) + model.g(&x) * DVector::from_column_slice(&out.u);
                let w: Vec<f64> = f.samples(0).to_vec();
                let conds: Vec<f64> = w
                    .iter()
                    .map(|wm| DVector::from_column_slice(&g).dot(&xdot) + b.value(&xs, &[*wm]))
                    .collect();
                let scaled = Measure::WassersteinBall {
                    alpha: 0.9,
                    epsilon,
                    support,
                };
                let est = risk::estimate(
                    &scaled,
                    &RiskInput::new(&conds).with_noise(&w),
                    risk::EvalPath::Program,
                )
                .unwrap();
                assert!(
                    (est.value - d.condition).abs() < 1e-6,
                    "ε = {epsilon}, step {k}: program {} vs row {}",
                    est.value,
                    d.condition
                );
                checked += 1;
            }
            clear = clear.min(b_clear(&xs));
            x = drcbf_core::dynamics::rk4_step(&model, &x, &DVector::from_vec(out.u), 0.01);
            let xps: Vec<f64> = xp.iter().copied().collect();
            let op = plain.step(k as f64 * 0.01, &xps, None).unwrap();
            clear_plain = clear_plain.min(b_clear(&xps));
            xp = drcbf_core::dynamics::rk4_step(&model, &xp, &DVector::from_vec(op.u), 0.01);
        }
        assert_eq!(checked, 14);
        println!("ε = {epsilon}: min clearance DR {clear:.4} m vs plain {clear_plain:.4} m");
        assert!(
            clear > clear_plain,
            "ε = {epsilon}: {clear} ≤ {clear_plain}"
        );
    }
}

fn b_clear(x: &[f64]) -> f64 {
    drcbf_core::barrier::clearance(circle().as_ref(), x)
}

#[test]
fn uncertain_centre_hessian_is_the_socp_second_order_sensitivity() {
    // ∇²R of the uncertain-centre SOCP through the filter, against central
    // differences of its gradient. The SOCP's gradient is accurate to ~1e-6 at the
    // filter's default tolerances, so the step is 1e-3 and the tolerance 5e-3
    // (crates/drcbf-core/tests/risk_centre_hessian.rs checks the Hessian at tight tolerances).
    let cen = || {
        BarrierSpec::UncertainCentre {
            name: "c".into(),
            centre: [1.55, 1.45],
            radius: 0.5,
        }
        .build()
        .unwrap()
    };
    let x = [1.1, 1.2, 0.3];
    for epsilon in [0.005, 0.01, 0.02] {
        let m = Measure::WassersteinBall {
            alpha: 0.9,
            epsilon,
            support: None,
        };
        let mut f = filter(cen(), m, 0.1);
        let (_, _, h) = f.risk_at(0, &x).unwrap();
        let step = 1e-3;
        let mut worst: f64 = 0.0;
        for i in 0..2 {
            let (mut xp, mut xm) = (x.to_vec(), x.to_vec());
            xp[i] += step;
            xm[i] -= step;
            let (_, gp, _) = f.risk_at(0, &xp).unwrap();
            let (_, gm, _) = f.risk_at(0, &xm).unwrap();
            for r in 0..2 {
                let fd = (gp[r] - gm[r]) / (2.0 * step);
                worst = worst.max((fd - h[(r, i)]).abs());
            }
        }
        // The old stand-in −2Σπ I = −2 I.
        let old = (h[(0, 0)] + 2.0)
            .abs()
            .max((h[(1, 1)] + 2.0).abs())
            .max(h[(0, 1)].abs());
        println!(
            "uncertain centre, ε = {epsilon}: |∇²R − FD| ≤ {worst:.2e}; |∇²R − (−2I)| = {old:.3}"
        );
        assert!(worst < 5e-3, "ε = {epsilon}: {worst:e}");
        assert!(
            old > 0.05,
            "ε = {epsilon}: the SOCP Hessian should differ from −2I here"
        );
    }
}
