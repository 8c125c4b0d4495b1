//! Each closed form against its Clarabel program, sensitivities against central
//! finite differences, translation equivariance, and the closed-form facts the
//! measures rest on (`closed_form_facts`: the paper's case 1 is the sample maximum,
//! its case 2 is at least `h + hi + α/(1−α)(hi − lo)`, the penalised form at λ = 1
//! is the empirical CVaR, the ball is `min(h + hi, CVaR + rε/(1−α))`).

use drcbf_core::risk::{estimate, EvalPath, Measure, RiskEngine, RiskEstimate, RiskInput, Support};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A random case: common nominal h, noise in [lo, hi] (some samples exactly on the
/// bounds, some repeated), optional non-uniform weights.
#[derive(Debug, Clone)]
struct Case {
    c: Vec<f64>,
    w: Vec<f64>,
    weights: Option<Vec<f64>>,
    support: Support,
    alpha: f64,
    lambda: f64,
    epsilon: f64,
    sigma: f64,
}

impl Case {
    fn input(&self) -> RiskInput<'_> {
        let mut i = RiskInput::new(&self.c)
            .with_noise(&self.w)
            .with_radius_scale(self.sigma);
        if let Some(p) = &self.weights {
            i = i.with_weights(p);
        }
        i
    }
    fn measures(&self) -> Vec<Measure> {
        let (alpha, lambda, support, epsilon) =
            (self.alpha, self.lambda, self.support, self.epsilon);
        vec![
            Measure::Mean,
            Measure::Worst,
            Measure::Cvar { alpha },
            Measure::PaperCase2 {
                alpha,
                lambda,
                support,
            },
            Measure::WassersteinPenalty {
                alpha,
                lambda,
                support,
            },
            Measure::WassersteinBall {
                alpha,
                epsilon,
                support: Some(support),
            },
            Measure::WassersteinBall {
                alpha,
                epsilon,
                support: None,
            },
        ]
    }
    fn on_bound(&self) -> bool {
        self.w
            .iter()
            .any(|&w| w == self.support.lo || w == self.support.hi)
    }
    fn min_gap(&self) -> f64 {
        let mut v = self.c.clone();
        v.sort_by(f64::total_cmp);
        v.windows(2)
            .map(|p| p[1] - p[0])
            .fold(f64::INFINITY, f64::min)
    }
}

fn random_case(rng: &mut ChaCha8Rng, i: usize) -> Case {
    let ns = [1usize, 2, 3, 5, 10, 20, 37, 100];
    let n = ns[i % ns.len()];
    let alphas = [0.9, 0.95, 0.5, 0.8, 0.99];
    let alpha = if i % 7 == 6 {
        rng.random_range(0.05..0.98)
    } else {
        alphas[i % alphas.len()]
    };
    let lo = rng.random_range(-1.0..0.0);
    let hi = rng.random_range(0.0..1.0);
    let h = rng.random_range(-3.0..3.0);
    let mut w: Vec<f64> = (0..n).map(|_| rng.random_range(lo..hi)).collect();
    match i % 5 {
        0 if n > 1 => w[0] = hi,
        1 if n > 1 => w[n - 1] = lo,
        2 if n > 2 => w[1] = w[0], // a tie
        _ => {}
    }
    let c = w.iter().map(|&x| h + x).collect();
    let weights = if i % 3 == 1 {
        let raw: Vec<f64> = (0..n).map(|_| rng.random_range(0.1..1.0)).collect();
        let s: f64 = raw.iter().sum();
        Some(raw.iter().map(|x| x / s).collect())
    } else {
        None
    };
    let lambdas = [0.0, 0.5, 1.0, 2.0];
    Case {
        c,
        w,
        weights,
        support: Support { lo, hi },
        alpha,
        lambda: if i % 11 == 10 {
            rng.random_range(0.0..3.0)
        } else {
            lambdas[i % 4]
        },
        epsilon: rng.random_range(0.0..0.3),
        sigma: if i.is_multiple_of(2) {
            1.0
        } else {
            rng.random_range(0.2..2.0)
        },
    }
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    let scale = if a.abs().max(b.abs()) > 10.0 {
        a.abs().max(b.abs())
    } else {
        1.0
    };
    (a - b).abs() <= tol * scale
}

#[test]
fn closed_forms_match_programs() {
    let mut rng = ChaCha8Rng::seed_from_u64(20260);
    let mut engine = RiskEngine::new();
    let mut compared_pi = 0;
    for i in 0..400 {
        let case = random_case(&mut rng, i);
        for m in case.measures() {
            let cf = engine
                .estimate(&m, &case.input(), EvalPath::ClosedForm)
                .unwrap();
            let pr = engine
                .estimate(&m, &case.input(), EvalPath::Program)
                .unwrap();
            assert!(
                close(cf.value, pr.value, 1e-7),
                "case {i} {m:?}: closed {} vs program {} ({case:?})",
                cf.value,
                pr.value
            );
            assert!(matches!(
                pr.status,
                drcbf_core::risk::SolveStatus::Clarabel { .. }
            ));
            if !cf.nonunique {
                compared_pi += 1;
                // Duals are as accurate as the solver's tolerances, relative to their size.
                let near = |a: f64, b: f64| (a - b).abs() <= 1e-6 * (1.0 + a.abs().max(b.abs()));
                for (a, b) in cf.pi.iter().zip(&pr.pi) {
                    assert!(
                        near(*a, *b),
                        "case {i} {m:?}: pi {:?} vs {:?}",
                        cf.pi,
                        pr.pi
                    );
                }
                assert!(
                    near(cf.d_support_hi, pr.d_support_hi),
                    "case {i} {m:?} d_hi {} {}",
                    cf.d_support_hi,
                    pr.d_support_hi
                );
                assert!(
                    near(cf.d_support_lo, pr.d_support_lo),
                    "case {i} {m:?} d_lo {} {}",
                    cf.d_support_lo,
                    pr.d_support_lo
                );
                assert!(
                    near(cf.d_radius, pr.d_radius),
                    "case {i} {m:?} d_radius {} {}",
                    cf.d_radius,
                    pr.d_radius
                );
            }
        }
    }
    assert!(
        compared_pi > 1000,
        "too few unique-dual comparisons: {compared_pi}"
    );
}

#[test]
fn translation_equivariance_of_sensitivities() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for i in 0..300 {
        let case = random_case(&mut rng, i);
        for m in case.measures() {
            for path in [EvalPath::ClosedForm, EvalPath::Program] {
                let e = estimate(&m, &case.input(), path).unwrap();
                let total: f64 = e.pi.iter().sum::<f64>() + e.d_support_hi + e.d_support_lo;
                assert!(
                    (total - 1.0).abs() < 1e-6,
                    "case {i} {m:?} {path:?}: Σπ + d = {total}"
                );
            }
            // ρ(c + t) = ρ(c) + t (noise unchanged: the bounds on c shift with c).
            let t = 0.731;
            let shifted: Vec<f64> = case.c.iter().map(|c| c + t).collect();
            let mut inp = case.input();
            inp.values = &shifted;
            let a = estimate(&m, &case.input(), EvalPath::ClosedForm)
                .unwrap()
                .value;
            let b = estimate(&m, &inp, EvalPath::ClosedForm).unwrap().value;
            assert!((b - a - t).abs() < 1e-9, "case {i} {m:?}");
        }
    }
}

/// The value of `m` on `case`, with the measure's support replaced by the case's
/// (so that finite differences in the support bounds reach the measure).
fn value_at(m: &Measure, case: &Case) -> f64 {
    let s = case.support;
    let m = match *m {
        Measure::PaperCase2 { alpha, lambda, .. } => Measure::PaperCase2 {
            alpha,
            lambda,
            support: s,
        },
        Measure::WassersteinPenalty { alpha, lambda, .. } => Measure::WassersteinPenalty {
            alpha,
            lambda,
            support: s,
        },
        Measure::WassersteinBall {
            alpha,
            epsilon,
            support: Some(_),
        } => Measure::WassersteinBall {
            alpha,
            epsilon,
            support: Some(s),
        },
        other => other,
    };
    estimate(&m, &case.input(), EvalPath::ClosedForm)
        .unwrap()
        .value
}

#[test]
fn sensitivities_match_finite_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(99);
    let h = 1e-6;
    let mut checked = 0;
    for i in 0..300 {
        let case = random_case(&mut rng, i);
        if case.min_gap() < 1e-3 || case.on_bound() {
            continue;
        }
        for m in case.measures() {
            let e: RiskEstimate = estimate(&m, &case.input(), EvalPath::ClosedForm).unwrap();
            if let Measure::WassersteinBall {
                alpha,
                epsilon,
                support: Some(_),
            } = m
            {
                // Skip the cap switch.
                let k = 1.0 / (1.0 - alpha);
                let cv = value_at(&Measure::Cvar { alpha }, &case);
                if (cv + k * epsilon * case.sigma - e.value).abs() < 1e-9 {
                    // uncapped; fine unless the cap is within reach
                    let mut up = case.clone();
                    up.c = case
                        .c
                        .iter()
                        .zip(&case.w)
                        .map(|(c, w)| c - w + case.support.hi)
                        .collect();
                    let cap = value_at(&Measure::Cvar { alpha }, &up);
                    if (cap - e.value).abs() < 1e-3 {
                        continue;
                    }
                }
            }
            // π_m: move c_m and w_m together (h, hence the bounds on c, fixed).
            for j in 0..case.c.len() {
                let (mut a, mut b) = (case.clone(), case.clone());
                a.c[j] += h;
                a.w[j] += h;
                b.c[j] -= h;
                b.w[j] -= h;
                let fd = (value_at(&m, &a) - value_at(&m, &b)) / (2.0 * h);
                assert!(
                    (fd - e.pi[j]).abs() < 1e-5,
                    "case {i} {m:?} π_{j}: fd {fd} vs {}",
                    e.pi[j]
                );
            }
            // d_support_hi / lo: shift the noise bounds (c, w fixed).
            let (mut a, mut b) = (case.clone(), case.clone());
            a.support.hi += h;
            b.support.hi -= h;
            let fd = (value_at(&m, &a) - value_at(&m, &b)) / (2.0 * h);
            assert!(
                (fd - e.d_support_hi).abs() < 1e-5,
                "case {i} {m:?} d_hi: fd {fd} vs {}",
                e.d_support_hi
            );
            let (mut a, mut b) = (case.clone(), case.clone());
            a.support.lo += h;
            b.support.lo -= h;
            let fd = (value_at(&m, &a) - value_at(&m, &b)) / (2.0 * h);
            assert!(
                (fd - e.d_support_lo).abs() < 1e-5,
                "case {i} {m:?} d_lo: fd {fd} vs {}",
                e.d_support_lo
            );
            // d_radius: the effective radius σε, moved through σ.
            if case.epsilon > 0.0 {
                let (mut a, mut b) = (case.clone(), case.clone());
                a.sigma += h / case.epsilon;
                b.sigma -= h / case.epsilon;
                let fd = (value_at(&m, &a) - value_at(&m, &b)) / (2.0 * h);
                assert!(
                    (fd - e.d_radius).abs() < 1e-4,
                    "case {i} {m:?} d_radius: fd {fd} vs {}",
                    e.d_radius
                );
            }
            checked += 1;
        }
    }
    assert!(checked > 500, "only {checked} FD checks ran");
}

#[test]
fn cvar_integrality_in_floating_point() {
    // (1 − 0.9)·10 = 0.9999999999999998: k = 1, the maximum.
    let c: Vec<f64> = (0..10).map(|i| i as f64).collect();
    let e = estimate(
        &Measure::Cvar { alpha: 0.9 },
        &RiskInput::new(&c),
        EvalPath::ClosedForm,
    )
    .unwrap();
    assert_eq!(e.value, 9.0);
    assert_eq!(e.pi[9], 1.0);
    assert!(e.nonunique, "integral k: η is not unique");
    // k = 2.5 at α = 0.75, N = 10: (9 + 8 + 0.5·7)/2.5.
    let e = estimate(
        &Measure::Cvar { alpha: 0.75 },
        &RiskInput::new(&c),
        EvalPath::ClosedForm,
    )
    .unwrap();
    assert!((e.value - (9.0 + 8.0 + 0.5 * 7.0) / 2.5).abs() < 1e-12);
    assert_eq!(e.var, Some(7.0));
    assert!(!e.nonunique);
    // Weighted, mass 1−α = 0.25 exactly used by the top two samples.
    let p = [0.05, 0.05, 0.05, 0.05, 0.05, 0.05, 0.1, 0.15, 0.15, 0.3];
    let e = estimate(
        &Measure::Cvar { alpha: 0.75 },
        &RiskInput::new(&c).with_weights(&p),
        EvalPath::ClosedForm,
    )
    .unwrap();
    assert!((e.value - 9.0).abs() < 1e-12, "{}", e.value);
    let e = estimate(
        &Measure::Cvar { alpha: 0.6 },
        &RiskInput::new(&c).with_weights(&p),
        EvalPath::ClosedForm,
    )
    .unwrap();
    assert!(
        (e.value - (0.3 * 9.0 + 0.1 * 8.0) / 0.4).abs() < 1e-12,
        "{}",
        e.value
    );
}

#[test]
fn closed_form_facts() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for i in 0..100 {
        let case = random_case(&mut rng, i);
        let (alpha, support) = (case.alpha, case.support);
        let h = case.c[0] - case.w[0];
        let k = 1.0 / (1.0 - alpha);
        let cvar = value_at(&Measure::Cvar { alpha }, &case);
        let max = case.c.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        // The paper's case 1 is the maximum, whatever α.
        assert!((value_at(&Measure::Worst, &case) - max).abs() < 1e-12);
        // Its case 2 as written is at least h + hi + α/(1−α)(hi − lo).
        let c2 = value_at(
            &Measure::PaperCase2 {
                alpha,
                lambda: case.lambda,
                support,
            },
            &case,
        );
        assert!(c2 >= h + support.hi + alpha / (1.0 - alpha) * (support.hi - support.lo) - 1e-9);
        // The penalised Wasserstein form at λ = 1 is the empirical CVaR.
        let pen = value_at(
            &Measure::WassersteinPenalty {
                alpha,
                lambda: 1.0,
                support,
            },
            &case,
        );
        assert!((pen - cvar).abs() < 1e-12);
        // The ball of radius r = σε: min(h + hi, CVaR + r/(1−α)) with a support,
        // CVaR + r/(1−α) without.
        let r = case.epsilon * case.sigma;
        let ball = value_at(
            &Measure::WassersteinBall {
                alpha,
                epsilon: case.epsilon,
                support: Some(support),
            },
            &case,
        );
        assert!((ball - (h + support.hi).min(cvar + k * r)).abs() < 1e-9);
        let ball = value_at(
            &Measure::WassersteinBall {
                alpha,
                epsilon: case.epsilon,
                support: None,
            },
            &case,
        );
        assert!((ball - (cvar + k * r)).abs() < 1e-9);
    }
}

#[test]
fn single_sample() {
    let c = [0.3];
    let w = [0.1];
    let s = Support { lo: -0.5, hi: 0.5 };
    let inp = RiskInput::new(&c).with_noise(&w);
    for m in [
        Measure::Cvar { alpha: 0.95 },
        Measure::Worst,
        Measure::Mean,
        Measure::WassersteinPenalty {
            alpha: 0.95,
            lambda: 0.5,
            support: s,
        },
    ] {
        let e = estimate(&m, &inp, EvalPath::ClosedForm).unwrap();
        let p = estimate(&m, &inp, EvalPath::Program).unwrap();
        assert!((e.value - p.value).abs() < 1e-8);
    }
    let e = estimate(&Measure::Cvar { alpha: 0.95 }, &inp, EvalPath::ClosedForm).unwrap();
    assert_eq!((e.value, e.pi[0]), (0.3, 1.0));
}

#[test]
fn engine_reuses_buffers() {
    let c: Vec<f64> = (0..100).map(|i| ((i * 37) % 101) as f64 * 0.01).collect();
    let mut engine = RiskEngine::new();
    let mut out = RiskEstimate::default();
    let m = Measure::Cvar { alpha: 0.95 };
    engine
        .evaluate(&m, &RiskInput::new(&c), EvalPath::ClosedForm, &mut out)
        .unwrap();
    let cap = out.pi.capacity();
    let ptr = out.pi.as_ptr();
    for _ in 0..10 {
        engine
            .evaluate(&m, &RiskInput::new(&c), EvalPath::ClosedForm, &mut out)
            .unwrap();
    }
    assert_eq!((out.pi.capacity(), out.pi.as_ptr()), (cap, ptr));
}

#[test]
fn reused_solver_gives_the_same_answers() {
    // Same measure and N, new numbers each call: the kept Clarabel solver is
    // updated in place (q, A, b all change: α, λ, ε, c, w are redrawn).
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut fresh = RiskEngine::new();
    let mut kept = RiskEngine::new();
    kept.reuse_solver = true;
    for k in 0..7 {
        for _ in 0..25 {
            let mut case = random_case(&mut rng, 4); // N = 10 every time
            case.alpha = rng.random_range(0.5..0.99);
            case.lambda = rng.random_range(0.0..2.0);
            let m = case.measures()[k];
            let a = fresh
                .estimate(&m, &case.input(), EvalPath::Program)
                .unwrap();
            let b = kept.estimate(&m, &case.input(), EvalPath::Program).unwrap();
            assert!(
                (a.value - b.value).abs() < 1e-8 * (1.0 + a.value.abs()),
                "{m:?}: {} vs {}",
                a.value,
                b.value
            );
            for (x, y) in a.pi.iter().zip(&b.pi) {
                assert!(
                    (x - y).abs() < 1e-6 * (1.0 + x.abs()),
                    "{m:?}: pi {:?} vs {:?}",
                    a.pi,
                    b.pi
                );
            }
        }
    }
}

/// The sample-worst law attains the ball's worst case: its CVaR equals the value
/// of the ball's convex program (Clarabel) on the same samples without a
/// support, and with one it is a law on the support inside the ball, so never
/// above the program's value.
#[test]
fn the_sample_worst_law_attains_the_balls_program_value() {
    use drcbf_core::noise::{DiscreteLaw, SampleAdversary};
    let mut rng = ChaCha8Rng::seed_from_u64(77);
    let (mut law, mut scratch) = (DiscreteLaw::default(), Vec::new());
    let mut worst: f64 = 0.0;
    for trial in 0..40 {
        let n = [5, 20, 60, 100][trial % 4];
        let alpha = [0.9, 0.95][trial % 2];
        let eps = 0.01 + 0.002 * trial as f64;
        let h0 = -0.3 + 0.01 * trial as f64;
        let w: Vec<f64> = (0..n).map(|_| rng.random_range(-0.3..0.3)).collect();
        let c: Vec<f64> = w.iter().map(|v| h0 + v).collect();
        for support in [None, Some(Support { lo: -0.3, hi: 0.3 })] {
            let m = Measure::WassersteinBall {
                alpha,
                epsilon: eps,
                support,
            };
            let program = estimate(&m, &RiskInput::new(&c).with_noise(&w), EvalPath::Program)
                .expect("program")
                .value;
            SampleAdversary::SampleWorst { radius: eps }.law_into(
                &w,
                alpha,
                (h0, 1.0),
                support.map(|s| s.hi),
                &mut law,
                &mut scratch,
            );
            let attained = h0 + law.cvar_upper(alpha);
            assert!(law.w1_to_samples(&w, &mut scratch) <= eps);
            match support {
                None => {
                    worst = worst.max((attained - program).abs());
                    assert!(
                        (attained - program).abs() < 1e-6 * (1.0 + program.abs()),
                        "trial {trial}: law {attained} vs program {program}"
                    );
                }
                Some(s) => {
                    assert_eq!(law.mass_outside(s.lo, s.hi), 0.0);
                    assert!(
                        attained <= program + 1e-6,
                        "trial {trial}: {attained} > {program}"
                    );
                }
            }
        }
    }
    println!("worst |CVaR(sample-worst) − program| without a support: {worst:e}");
}
