use super::*;
use crate::noise::{normal_cdf, Noise};
use crate::risk::{estimate, EvalPath, Measure, RiskInput};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn sorted(c: &[f64]) -> Vec<f64> {
    let mut v = c.to_vec();
    v.sort_by(f64::total_cmp);
    v
}

/// Two-pass mean and population standard deviation, written out directly.
fn direct_moments(c: &[f64]) -> (f64, f64) {
    let n = c.len() as f64;
    let m = c.iter().sum::<f64>() / n;
    let v = c.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / n;
    (m, v.sqrt())
}

#[test]
#[allow(clippy::needless_range_loop)]
fn scores_and_ranks_are_the_textbook_ones() {
    assert!((gaussian_score(0.95) - 1.6448536269514722).abs() < 1e-13);
    assert!((gaussian_score(0.5)).abs() < 1e-15);
    for a in [0.01, 0.3, 0.9, 0.99, 0.999_999] {
        assert!((normal_cdf(gaussian_score(a)) - a).abs() < 1e-14 * a.max(1e-3) / 1e-3);
    }
    assert!((cantelli_score(0.95) - 19f64.sqrt()).abs() < 1e-14);
    // ⌈(N + 1) 0.95⌉ ≤ N from N = 19 on.
    assert_eq!(conformal_rank(18, 0.95), None);
    assert_eq!(conformal_rank(19, 0.95), Some(19));
    assert_eq!(conformal_rank(99, 0.95), Some(95));
    assert_eq!(conformal_rank(100, 0.95), Some(96));
    assert_eq!(conformal_min_samples(0.95), 19);
    // 0.95^59 = 0.0485 ≤ 0.05 < 0.95^58 = 0.051.
    assert_eq!(sample_var_rank(58, 0.95, 0.05), None);
    assert_eq!(sample_var_rank(59, 0.95, 0.05), Some(59));
    assert_eq!(sample_var_min_samples(0.95, 0.05), 59);
    // N = 1000: the least k with P(Bin(1000, 0.95) ≤ k − 1) ≥ 0.95, by summing
    // the pmf directly in log space.
    let n = 1000usize;
    let p = 0.95f64;
    let ln_pmf = |j: usize| {
        let lg = |x: f64| statrs::function::gamma::ln_gamma(x);
        lg(n as f64 + 1.0) - lg(j as f64 + 1.0) - lg((n - j) as f64 + 1.0)
            + j as f64 * p.ln()
            + (n - j) as f64 * (1.0 - p).ln()
    };
    let mut cdf = 0.0;
    let mut k_direct = 0;
    for j in 0..n {
        cdf += ln_pmf(j).exp();
        if cdf >= 0.95 {
            k_direct = j + 1;
            break;
        }
    }
    assert_eq!(sample_var_rank(n, p, 0.05), Some(k_direct));
    assert!(k_direct > 950 && k_direct < 965, "{k_direct}");
}

#[test]
fn each_baseline_equals_a_direct_computation_on_random_samples() {
    let mut rng = ChaCha8Rng::seed_from_u64(26);
    for case in 0..400 {
        let n = 60 + case % 90;
        let c: Vec<f64> = (0..n).map(|_| rng.random_range(-2.0..1.0)).collect();
        let alpha = rng.random_range(0.55..0.97);
        let input = RiskInput::new(&c);
        let (m, s) = direct_moments(&c);
        let g = estimate(&Measure::Gaussian { alpha }, &input, EvalPath::ClosedForm).unwrap();
        let z = Noise::Gaussian {
            mean: 0.0,
            std: 1.0,
        }
        .quantile(alpha);
        assert!((g.value - (m + z * s)).abs() < 1e-9, "case {case}");
        let mo = estimate(&Measure::Moment { alpha }, &input, EvalPath::ClosedForm).unwrap();
        assert!((mo.value - (m + (alpha / (1.0 - alpha)).sqrt() * s)).abs() < 1e-12);
        let srt = sorted(&c);
        if let Some(k) = conformal_rank(n, alpha) {
            let q = estimate(&Measure::Conformal { alpha }, &input, EvalPath::ClosedForm).unwrap();
            // The rank by its definition: the least k with k ≥ (N + 1) α.
            let k_def = (1..=n).find(|&k| k as f64 >= (n as f64 + 1.0) * alpha - 1e-9);
            assert_eq!(Some(k), k_def);
            assert_eq!(q.value, srt[k - 1]);
            assert_eq!(q.pi.iter().sum::<f64>(), 1.0);
        }
        let delta = 0.05;
        if let Some(k) = sample_var_rank(n, alpha, delta) {
            let q = estimate(
                &Measure::SampleVar { alpha, delta },
                &input,
                EvalPath::ClosedForm,
            )
            .unwrap();
            assert_eq!(q.value, srt[k - 1]);
            assert!(binomial_cdf(k - 1, n, alpha) >= 1.0 - delta);
            assert!(k == 1 || binomial_cdf(k - 2, n, alpha) < 1.0 - delta);
        }
    }
}

/// π against central differences of ρ in each value, away from ties.
#[test]
fn weights_are_the_derivatives_in_the_values() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let h = 1e-6;
    for case in 0..60 {
        let n = 70 + case;
        let c: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
        let alpha = 0.9;
        for measure in [
            Measure::Gaussian { alpha },
            Measure::Moment { alpha },
            Measure::Conformal { alpha },
            Measure::SampleVar { alpha, delta: 0.1 },
        ] {
            let e = estimate(&measure, &RiskInput::new(&c), EvalPath::ClosedForm).unwrap();
            for m in (0..n).step_by(7) {
                let mut up = c.clone();
                let mut dn = c.clone();
                up[m] += h;
                dn[m] -= h;
                let f = |v: &[f64]| {
                    estimate(&measure, &RiskInput::new(v), EvalPath::ClosedForm)
                        .unwrap()
                        .value
                };
                let fd = (f(&up) - f(&dn)) / (2.0 * h);
                assert!(
                    (fd - e.pi[m]).abs() < 1e-6,
                    "{measure:?} case {case} m {m}: fd {fd} vs π {}",
                    e.pi[m]
                );
            }
            assert!((e.pi.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        }
    }
}

/// A nonlinear family `c_m(x)` in a 3-D state, with its exact gradient and
/// Hessian.
struct Family {
    a: Vec<[f64; 3]>,
    b: Vec<f64>,
}

impl Family {
    fn value(&self, m: usize, x: &[f64; 3]) -> f64 {
        let a = self.a[m];
        let t = a[0] * x[0] + a[1] * x[1] + a[2] * x[2];
        t.sin() * self.b[m] + 0.5 * x[0] * x[1] + a[2] * x[2] * x[2]
    }
    fn grad(&self, m: usize, x: &[f64; 3]) -> [f64; 3] {
        let a = self.a[m];
        let t = a[0] * x[0] + a[1] * x[1] + a[2] * x[2];
        let k = t.cos() * self.b[m];
        [
            k * a[0] + 0.5 * x[1],
            k * a[1] + 0.5 * x[0],
            k * a[2] + 2.0 * a[2] * x[2],
        ]
    }
    fn hess(&self, m: usize, x: &[f64; 3]) -> [[f64; 3]; 3] {
        let a = self.a[m];
        let t = a[0] * x[0] + a[1] * x[1] + a[2] * x[2];
        let k = -t.sin() * self.b[m];
        let mut out = [[0.0; 3]; 3];
        for r in 0..3 {
            for c in 0..3 {
                out[r][c] = k * a[r] * a[c];
            }
        }
        out[0][1] += 0.5;
        out[1][0] += 0.5;
        out[2][2] += 2.0 * a[2];
        out
    }
    /// ρ, ∇ρ = Σ π ∇c and ∇²ρ = Σ π ∇²c (+ the spread term).
    #[allow(clippy::needless_range_loop)]
    fn risk(&self, measure: &Measure, x: &[f64; 3]) -> (f64, [f64; 3], DMatrix<f64>) {
        let n = self.b.len();
        let c: Vec<f64> = (0..n).map(|m| self.value(m, x)).collect();
        let e = estimate(measure, &RiskInput::new(&c), EvalPath::ClosedForm).unwrap();
        let mut g = [0.0; 3];
        let mut h = DMatrix::zeros(3, 3);
        let mut curv = SpreadCurvature::new(3);
        for m in 0..n {
            let gm = self.grad(m, x);
            let hm = self.hess(m, x);
            for r in 0..3 {
                g[r] += e.pi[m] * gm[r];
                for k in 0..3 {
                    h[(r, k)] += e.pi[m] * hm[r][k];
                }
            }
            if let Some(sp) = &e.spread {
                curv.add(sp, 1.0 / n as f64, c[m], &gm);
            }
        }
        if let Some(sp) = &e.spread {
            curv.add_to(sp, &mut h);
        }
        (e.value, g, h)
    }
}

#[test]
fn state_gradients_and_hessians_match_finite_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let n = 80;
    let fam = Family {
        a: (0..n)
            .map(|_| {
                [
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                ]
            })
            .collect(),
        b: (0..n).map(|_| rng.random_range(0.2..1.5)).collect(),
    };
    let step = 1e-5;
    let mut worst_g: f64 = 0.0;
    let mut worst_h: f64 = 0.0;
    for trial in 0..20 {
        let x = [
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        ];
        for measure in [
            Measure::Gaussian { alpha: 0.95 },
            Measure::Moment { alpha: 0.9 },
            Measure::Conformal { alpha: 0.9 },
            Measure::SampleVar {
                alpha: 0.9,
                delta: 0.05,
            },
        ] {
            let (_, g, h) = fam.risk(&measure, &x);
            for i in 0..3 {
                let mut up = x;
                let mut dn = x;
                up[i] += step;
                dn[i] -= step;
                let (fu, gu, _) = fam.risk(&measure, &up);
                let (fd, gd, _) = fam.risk(&measure, &dn);
                let fdg = (fu - fd) / (2.0 * step);
                // The order statistics switch samples where two cross: a FD
                // across a switch is not a derivative, skip it.
                let smooth = matches!(measure, Measure::Gaussian { .. } | Measure::Moment { .. })
                    || (gu[i] - gd[i]).abs() < 1e-3;
                if !smooth {
                    continue;
                }
                worst_g = worst_g.max((fdg - g[i]).abs());
                assert!(
                    (fdg - g[i]).abs() < 1e-7,
                    "{measure:?} trial {trial}: ∂{i} fd {fdg} vs {}",
                    g[i]
                );
                for k in 0..3 {
                    let fdh = (gu[k] - gd[k]) / (2.0 * step);
                    worst_h = worst_h.max((fdh - h[(k, i)]).abs());
                    assert!(
                        (fdh - h[(k, i)]).abs() < 1e-5,
                        "{measure:?} trial {trial}: ∂²{k}{i} fd {fdh} vs {}",
                        h[(k, i)]
                    );
                }
            }
        }
    }
    println!("worst |FD − ∇ρ| {worst_g:.2e}, |FD − ∇²ρ| {worst_h:.2e}");
}

/// Without the spread term the moment forms' Hessian is wrong for general `c_m(x)`:
/// the test above would fail without it.
#[test]
#[allow(clippy::needless_range_loop)]
fn the_spread_term_is_needed_for_general_samples() {
    let n = 50;
    let fam = Family {
        a: (0..n)
            .map(|m| [0.3 + 0.01 * m as f64, -0.2, 0.1 * (m % 5) as f64])
            .collect(),
        b: (0..n).map(|m| 0.5 + 0.02 * m as f64).collect(),
    };
    let x = [0.2, -0.4, 0.3];
    let measure = Measure::Gaussian { alpha: 0.95 };
    let c: Vec<f64> = (0..n).map(|m| fam.value(m, &x)).collect();
    let e = estimate(&measure, &RiskInput::new(&c), EvalPath::ClosedForm).unwrap();
    let (_, _, full) = fam.risk(&measure, &x);
    let mut term = DMatrix::zeros(3, 3);
    let mut curv = SpreadCurvature::new(3);
    let sp = e.spread.unwrap();
    for m in 0..n {
        curv.add(&sp, 1.0 / n as f64, c[m], &fam.grad(m, &x));
    }
    curv.add_to(&sp, &mut term);
    assert!(term.norm() > 1e-3 * full.norm(), "{term}");
}

/// Cantelli: with the world's exact mean and standard deviation of `c = h₀ + σ w`,
/// `m + sqrt(α/(1−α)) s ≤ 0` gives `P(c > 0) ≤ 1 − α`, for every law.
#[test]
fn the_moment_bound_holds_for_every_law_with_the_exact_moments() {
    let mut rng = ChaCha8Rng::seed_from_u64(2718);
    let mut checked = 0;
    let mut tightest: f64 = 0.0;
    for case in 0..3000 {
        let base = match case % 5 {
            0 => Noise::Gaussian {
                mean: rng.random_range(-0.2..0.2),
                std: rng.random_range(0.01..0.5),
            },
            1 => Noise::Laplace {
                mean: rng.random_range(-0.2..0.2),
                scale: rng.random_range(0.01..0.5),
            },
            2 => Noise::StudentT {
                mean: 0.0,
                scale: rng.random_range(0.01..0.3),
                dof: rng.random_range(2.2..8.0),
            },
            3 => {
                let lo = rng.random_range(-0.5..0.0);
                Noise::Uniform {
                    lo,
                    hi: lo + rng.random_range(0.01..1.0),
                }
            }
            _ => Noise::Mixture {
                mean1: 0.0,
                std1: rng.random_range(0.01..0.1),
                mean2: rng.random_range(0.1..0.8),
                std2: rng.random_range(0.01..0.2),
                weight: rng.random_range(0.01..0.3),
            },
        };
        let alpha = rng.random_range(0.5..0.99);
        let law = if case % 3 == 0 {
            Noise::CvarWorst {
                base: Box::new(base),
                alpha,
                radius: rng.random_range(0.001..0.1),
                hi: None,
            }
        } else {
            base
        };
        let (mu, sd) = (law.mean().unwrap(), law.std_dev());
        let sigma = rng.random_range(0.5..2.0);
        let k = cantelli_score(alpha);
        // h₀ at and below the bound's boundary: ρ = h₀ + σ(μ + k sd) ≤ 0.
        let h0 = -sigma * (mu + k * sd) - rng.random_range(0.0..0.2) * sigma * sd;
        let rho = h0 + sigma * (mu + k * sd);
        assert!(rho <= 1e-12);
        let p_true = law.sf(-h0 / sigma);
        checked += 1;
        tightest = tightest.max(p_true / (1.0 - alpha));
        assert!(
            p_true <= 1.0 - alpha + 1e-12,
            "case {case}: {law:?} P_true {p_true} > 1 − α = {}",
            1.0 - alpha
        );
    }
    assert_eq!(checked, 3000);
    // The bound is valid, and far from tight for these laws.
    assert!(tightest < 1.0, "{tightest}");
}

/// A normal 4σ interval around `p` for a frequency over `n` independent trials.
fn within_binomial(hits: usize, n: usize, p: f64) -> bool {
    let f = hits as f64 / n as f64;
    (f - p).abs() <= 4.0 * (p * (1.0 - p) / n as f64).sqrt() + 1.0 / n as f64
}

/// Conformal: over independent draws of N samples and one new draw, the new one
/// exceeds the selected sample with frequency `1 − k/(N + 1) ≤ 1 − α`; the sample
/// VaR's order statistic falls below the true α-quantile with frequency ≤ δ.
#[test]
fn order_statistic_coverage_is_within_its_binomial_interval() {
    let mut rng = ChaCha8Rng::seed_from_u64(99);
    let draws = 20_000;
    for (law, n, alpha) in [
        (
            Noise::Gaussian {
                mean: 0.0,
                std: 0.1,
            },
            50,
            0.95,
        ),
        (
            Noise::Laplace {
                mean: 0.1,
                scale: 0.2,
            },
            100,
            0.9,
        ),
        (
            Noise::StudentT {
                mean: 0.0,
                scale: 0.1,
                dof: 3.0,
            },
            100,
            0.95,
        ),
    ] {
        let k = conformal_rank(n, alpha).unwrap();
        let delta = 0.1;
        let kv = sample_var_rank(n, alpha, delta).unwrap();
        let var_true = law.quantile(alpha);
        let mut missed = 0;
        let mut below = 0;
        let mut w = vec![0.0; n];
        for _ in 0..draws {
            law.fill(&mut rng, &mut w);
            let q = estimate(
                &Measure::Conformal { alpha },
                &RiskInput::new(&w),
                EvalPath::ClosedForm,
            )
            .unwrap()
            .value;
            let new = law.sample(&mut rng);
            missed += usize::from(new > q);
            let v = estimate(
                &Measure::SampleVar { alpha, delta },
                &RiskInput::new(&w),
                EvalPath::ClosedForm,
            )
            .unwrap()
            .value;
            below += usize::from(v < var_true);
        }
        let promised = 1.0 - k as f64 / (n as f64 + 1.0);
        assert!(promised <= 1.0 - alpha + 1e-12);
        assert!(
            within_binomial(missed, draws, promised),
            "{law:?}: conformal missed {missed}/{draws}, promised {promised}"
        );
        // P(c_(k) < VaR) = 1 − P(Bin(N, α) ≤ k − 1) exactly for a continuous law.
        let p_below = 1.0 - binomial_cdf(kv - 1, n, alpha);
        assert!(p_below <= delta);
        assert!(
            within_binomial(below, draws, p_below),
            "{law:?}: sample-var below the VaR {below}/{draws}, exact {p_below}"
        );
    }
}

#[test]
fn bad_uses_are_typed_errors() {
    let c = [0.1, 0.2, 0.3];
    let e = estimate(
        &Measure::Conformal { alpha: 0.95 },
        &RiskInput::new(&c),
        EvalPath::ClosedForm,
    )
    .unwrap_err();
    assert_eq!(
        e,
        RiskError::TooFewSamples {
            measure: "Conformal",
            got: 3,
            needed: 19
        }
    );
    assert!(e.to_string().contains("at least 19 samples"), "{e}");
    let e = estimate(
        &Measure::Gaussian { alpha: 0.95 },
        &RiskInput::new(&c),
        EvalPath::Program,
    )
    .unwrap_err();
    assert!(matches!(e, RiskError::NoProgram { .. }), "{e}");
    let p = [0.2, 0.3, 0.5];
    let e = estimate(
        &Measure::Conformal { alpha: 0.5 },
        &RiskInput::new(&c).with_weights(&p),
        EvalPath::ClosedForm,
    )
    .unwrap_err();
    assert!(matches!(e, RiskError::UniformOnly { .. }), "{e}");
    let e = estimate(
        &Measure::SampleVar {
            alpha: 0.5,
            delta: 1.5,
        },
        &RiskInput::new(&c),
        EvalPath::ClosedForm,
    )
    .unwrap_err();
    assert!(e.to_string().contains("`delta` = 1.5"), "{e}");
    // Weighted moments: the weighted mean and standard deviation.
    let g = estimate(
        &Measure::Moment { alpha: 0.5 },
        &RiskInput::new(&c).with_weights(&p),
        EvalPath::ClosedForm,
    )
    .unwrap();
    let m = 0.2 * 0.1 + 0.3 * 0.2 + 0.5 * 0.3;
    let v = 0.2 * (0.1f64 - m).powi(2) + 0.3 * (0.2f64 - m).powi(2) + 0.5 * (0.3f64 - m).powi(2);
    assert!((g.value - (m + v.sqrt())).abs() < 1e-15);
}
