//! The adversarial truths: the CVaR-worst and the
//! chance-worst laws inside a type-1 Wasserstein ball, as push-forwards of a base
//! law by a monotone map. Every identity is checked against an independent
//! numerical integral (composite Gauss–Legendre split at every break point of the
//! laws) or against seeded samples.

use drcbf_core::batch::Shift;
use drcbf_core::noise::{normal_cdf, normal_pdf, AdversarialMap, Noise};
use drcbf_core::premise::{mean as premise_mean, w1_to_empirical};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

const GL_X: [f64; 5] = [
    0.148_874_338_981_631_2,
    0.433_395_394_129_247_2,
    0.679_409_568_299_024_4,
    0.865_063_366_688_984_5,
    0.973_906_528_517_171_7,
];
const GL_W: [f64; 5] = [
    0.295_524_224_714_752_9,
    0.269_266_719_309_996_4,
    0.219_086_362_515_982,
    0.149_451_349_150_580_6,
    0.066_671_344_308_688_1,
];

/// `∫ f` over `[knots[0], knots[last]]`: `panels` 10-point Gauss–Legendre panels
/// on each piece between consecutive knots (sorted, deduplicated here).
fn integrate<F: Fn(f64) -> f64>(f: F, knots: &[f64], panels: usize) -> f64 {
    let mut k: Vec<f64> = knots.iter().copied().filter(|x| x.is_finite()).collect();
    k.sort_by(f64::total_cmp);
    k.dedup();
    let mut total = 0.0;
    for w in k.windows(2) {
        let h = (w[1] - w[0]) / panels as f64;
        for i in 0..panels {
            let (a, b) = (w[0] + h * i as f64, w[0] + h * (i + 1) as f64);
            let (m, r) = (0.5 * (a + b), 0.5 * (b - a));
            let mut s = 0.0;
            for (x, wt) in GL_X.iter().zip(GL_W.iter()) {
                s += wt * (f(m - r * x) + f(m + r * x));
            }
            total += s * r;
        }
    }
    total
}

fn gaussian() -> Noise {
    Noise::Gaussian {
        mean: 0.02,
        std: 0.1,
    }
}

fn uniform() -> Noise {
    Noise::Uniform { lo: -0.3, hi: 0.3 }
}

fn cvar_worst(base: Noise, alpha: f64, radius: f64, hi: Option<f64>) -> Noise {
    let n = Noise::CvarWorst {
        base: Box::new(base),
        alpha,
        radius,
        hi,
    };
    n.validate().unwrap();
    n
}

fn chance_worst(base: Noise, threshold: f64, radius: f64) -> Noise {
    let n = Noise::ChanceWorst {
        base: Box::new(base),
        threshold,
        radius,
    };
    n.validate().unwrap();
    n
}

fn base_of(law: &Noise) -> &Noise {
    match law {
        Noise::CvarWorst { base, .. } | Noise::ChanceWorst { base, .. } => base,
        _ => panic!("not adversarial"),
    }
}

fn radius_of(law: &Noise) -> f64 {
    match law {
        Noise::CvarWorst { radius, .. } | Noise::ChanceWorst { radius, .. } => *radius,
        _ => panic!("not adversarial"),
    }
}

fn cvar_map(law: &Noise) -> drcbf_core::noise::CvarWorstMap {
    match law.adversarial_map() {
        Some(AdversarialMap::CvarWorst(m)) => m,
        other => panic!("{other:?}"),
    }
}

fn chance_map(law: &Noise) -> drcbf_core::noise::ChanceWorstMap {
    match law.adversarial_map() {
        Some(AdversarialMap::ChanceWorst(m)) => m,
        other => panic!("{other:?}"),
    }
}

/// Every point where the law's CDF or density is not smooth, plus a range that
/// holds all its mass (to ~1e-40 for the Gaussian base).
fn knots(law: &Noise) -> Vec<f64> {
    let mut k = vec![-1.5, 1.5, -0.3, 0.3];
    match law.adversarial_map() {
        Some(AdversarialMap::CvarWorst(m)) => {
            k.extend([m.q, m.q + m.delta, m.cut, m.hi, m.cut + m.delta]);
            k.extend([-0.3 + m.delta, 0.3 + m.delta]);
        }
        Some(AdversarialMap::ChanceWorst(m)) => k.extend([m.lo, m.threshold, m.atom]),
        None => {}
    }
    k
}

/// The six CVaR-worst cases: (law, whether the cap should bind).
fn cvar_cases() -> Vec<(Noise, bool)> {
    vec![
        (cvar_worst(gaussian(), 0.9, 0.02, None), false),
        (cvar_worst(gaussian(), 0.9, 0.005, Some(0.3)), false),
        (cvar_worst(gaussian(), 0.9, 0.03, Some(0.3)), true),
        (cvar_worst(uniform(), 0.9, 0.02, None), false),
        (cvar_worst(uniform(), 0.9, 0.001, Some(0.3)), false),
        (cvar_worst(uniform(), 0.9, 0.01, Some(0.3)), true),
    ]
}

fn chance_cases() -> Vec<Noise> {
    vec![
        chance_worst(gaussian(), 0.1, 0.005),
        chance_worst(uniform(), 0.1, 0.01),
        chance_worst(gaussian(), -0.05, 0.01),
    ]
}

fn all_cases() -> Vec<Noise> {
    let mut v: Vec<Noise> = cvar_cases().into_iter().map(|(l, _)| l).collect();
    v.extend(chance_cases());
    v
}

/// `∫ |F_P − F_Q|` numerically, split at both laws' break points.
fn w1_numeric(p: &Noise, q: &Noise) -> f64 {
    let mut k = knots(p);
    k.extend(knots(q));
    integrate(|t| (p.cdf(t) - q.cdf(t)).abs(), &k, 4_000)
}

#[test]
fn w1_to_the_base_is_the_radius() {
    for law in all_cases() {
        let base = base_of(&law);
        let r = radius_of(&law);
        let map = law.adversarial_map().unwrap();
        let quad = base.w1_distance(&law);
        let num = w1_numeric(base, &law);
        println!(
            "{:<60} r = {r:<6} |cost − r| = {:.1e}  |w1_distance − r| = {:.1e}  |∫|F − F'| − r| = {:.1e}",
            law_name(&law),
            (map.cost() - r).abs(),
            (quad - r).abs(),
            (num - r).abs(),
        );
        assert!(
            (map.cost() - r).abs() < 1e-12,
            "{law:?}: cost {}",
            map.cost()
        );
        assert!((quad - r).abs() < 1e-9, "{law:?}: w1_distance {quad}");
        assert!((num - r).abs() < 1e-9, "{law:?}: numeric {num}");
        // The moved law is stochastically larger: E' − E = W1.
        let dm = law.mean().unwrap() - base.mean().unwrap();
        assert!((dm - r).abs() < 1e-12);
        // Symmetric.
        assert!((law.w1_distance(base) - quad).abs() < 1e-12);
    }
}

fn law_name(law: &Noise) -> String {
    let b = match base_of(law) {
        Noise::Gaussian { .. } => "gaussian",
        Noise::Uniform { .. } => "uniform",
        _ => "?",
    };
    match law {
        Noise::CvarWorst {
            alpha, radius, hi, ..
        } => format!("cvar-worst({b}, α={alpha}, r={radius}, hi={hi:?})"),
        Noise::ChanceWorst {
            threshold, radius, ..
        } => format!("chance-worst({b}, t={threshold}, r={radius})"),
        _ => unreachable!(),
    }
}

#[test]
fn the_cap_binds_when_it_should_and_keeps_the_support() {
    for (law, binds) in cvar_cases() {
        let m = cvar_map(&law);
        assert_eq!(m.cap_binds, binds, "{law:?}: {m:?}");
        let Noise::CvarWorst { alpha, hi, .. } = law else {
            unreachable!()
        };
        if binds {
            assert!(m.level < alpha && m.cut == m.q, "{m:?}");
        } else {
            assert_eq!(m.level, alpha);
        }
        if let Some(h) = hi {
            assert!(m.atom_mass > 0.0);
            assert_eq!(law.atoms(), vec![(h, m.atom_mass)]);
            // The atom is the CDF's jump at hi.
            let jump = law.cdf(h) - law.cdf(h.next_down());
            assert!((jump - m.atom_mass).abs() < 1e-12, "{jump} vs {m:?}");
            if matches!(base_of(&law), Noise::Uniform { .. }) {
                // A uniform base on [lo, hi] stays on the support.
                assert_eq!(law.cdf(h), 1.0);
                assert_eq!(law.sf(h), 0.0);
                assert!(law.quantile(1.0 - 1e-12) <= h);
            }
        } else {
            assert!(law.atoms().is_empty());
            assert!(!m.cap_binds && m.hi.is_infinite());
        }
    }
}

/// `CVaR_α(X) = (1/(1−α)) ∫_α^1 F⁻¹(u) du` from the quantile function: for a
/// Gaussian base in the normal score `u = Φ(z)` (`z ≤ 8`, beyond which the tail holds < 1e-15), for a uniform base
/// in `u`, split at the levels where the quantile function kinks.
fn cvar_numeric(law: &Noise, alpha: f64, kink_levels: &[f64]) -> f64 {
    let std_normal = Noise::Gaussian {
        mean: 0.0,
        std: 1.0,
    };
    let inner: f64 = match base_of_or_self(law) {
        Noise::Gaussian { .. } => {
            let mut k: Vec<f64> = vec![std_normal.quantile(alpha), 8.0];
            k.extend(
                kink_levels
                    .iter()
                    .filter(|u| **u > alpha && **u < 1.0)
                    .map(|u| std_normal.quantile(*u)),
            );
            integrate(|z| law.quantile(normal_cdf(z)) * normal_pdf(z), &k, 2_000)
        }
        _ => {
            let mut k = vec![alpha, 1.0];
            k.extend(kink_levels.iter().filter(|u| **u > alpha && **u < 1.0));
            integrate(|u| law.quantile(u), &k, 2_000)
        }
    };
    inner / (1.0 - alpha)
}

fn base_of_or_self(law: &Noise) -> &Noise {
    match law {
        Noise::CvarWorst { base, .. } | Noise::ChanceWorst { base, .. } => base,
        other => other,
    }
}

#[test]
fn cvar_of_the_worst_law() {
    for (law, binds) in cvar_cases() {
        let base = base_of(&law);
        let Noise::CvarWorst { alpha, radius, .. } = law else {
            unreachable!()
        };
        let m = cvar_map(&law);
        let kinks = [m.level, base.cdf(m.cut), base.cdf(m.hi)];
        let c_base = cvar_numeric(base, alpha, &[]);
        // The numerical CVaR reproduces the closed forms of the bases.
        let closed = match *base {
            Noise::Gaussian { mean, std } => {
                let z = std_normal_quantile(alpha);
                mean + std * normal_pdf(z) / (1.0 - alpha)
            }
            Noise::Uniform { lo, hi } => 0.5 * (lo + alpha * (hi - lo) + hi),
            _ => unreachable!(),
        };
        assert!((c_base - closed).abs() < 1e-10, "{c_base} vs {closed}");
        let c_worst = cvar_numeric(&law, alpha, &kinks);
        let expect = if binds {
            // All of the upper 1 − α tail below hi is at hi; the rest of the
            // radius was spent below level α: + H_α(hi)/(1 − α), with
            // H_α(hi) = ∫_α^1 (hi − F⁻¹(u))₊ du = G(hi) − G(q) − α(hi − q).
            let (h, q) = (m.hi, base.quantile(alpha));
            let h_alpha = base.integrated_cdf(h) - base.integrated_cdf(q) - alpha * (h - q);
            closed + h_alpha / (1.0 - alpha)
        } else {
            closed + radius / (1.0 - alpha)
        };
        println!(
            "{:<60} CVaR_α(P) = {closed:.12} CVaR_α(P') = {c_worst:.12} expected {expect:.12}",
            law_name(&law)
        );
        assert!(
            (c_worst - expect).abs() < 1e-9,
            "{law:?}: {c_worst} vs {expect}"
        );
        if binds {
            assert!(c_worst < closed + radius / (1.0 - alpha));
            if matches!(*base, Noise::Uniform { .. }) {
                // Uniform on [lo, hi] with the cap at hi: the whole tail sits on hi.
                assert!((c_worst - m.hi).abs() < 1e-9, "{c_worst}");
            }
        }
    }
}

fn std_normal_quantile(u: f64) -> f64 {
    Noise::Gaussian {
        mean: 0.0,
        std: 1.0,
    }
    .quantile(u)
}

#[test]
fn chance_worst_moves_exactly_the_mass_below_the_threshold() {
    for law in chance_cases() {
        let base = base_of(&law);
        let Noise::ChanceWorst {
            threshold: t,
            radius,
            ..
        } = law
        else {
            unreachable!()
        };
        let m = chance_map(&law);
        assert_eq!(m.atom, t.next_up());
        assert!(m.lo < t);
        let k = knots(base);
        let pdf = |w: f64| {
            if w >= m.lo && w <= t {
                base.pdf(w)
            } else {
                0.0
            }
        };
        let mut kk = k.clone();
        kk.extend([m.lo, t]);
        let mass = integrate(pdf, &kk, 4_000);
        let cost = integrate(|w| (t - w) * pdf(w), &kk, 4_000);
        let lift = law.sf(t) - base.sf(t);
        println!(
            "{:<60} lo = {:.12} m = {:.12} ∫(t−w)dP = {cost:.15} ΔP(w>t) = {lift:.12}",
            law_name(&law),
            m.lo,
            m.mass
        );
        assert!((mass - m.mass).abs() < 1e-12, "{mass} vs {}", m.mass);
        assert!((cost - radius).abs() < 1e-12, "{cost} vs {radius}");
        assert!((lift - m.mass).abs() < 1e-14, "{lift} vs {}", m.mass);
        // The moved mass is strictly above t: excluded from cdf(t), on the atom.
        assert!((law.cdf(t) - base.cdf(m.lo)).abs() < 1e-15);
        assert_eq!(law.atoms(), vec![(m.atom, m.mass)]);
        assert!(law.sf(m.atom) < law.sf(t));
        assert_eq!(law.pdf(0.5 * (m.lo + t)), 0.0);
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let n = 100_000;
        let above = (0..n).filter(|_| law.sample(&mut rng) > t).count() as f64 / n as f64;
        assert!(
            (above - law.sf(t)).abs() < 5.0 * (0.25 / n as f64).sqrt(),
            "{above} vs {}",
            law.sf(t)
        );
    }
}

/// Kolmogorov–Smirnov statistic of sorted draws against a CDF with atoms:
/// the empirical CDF jumps at each distinct value from `i0/n` to `i1/n`; both
/// sides are compared, `F(x)` and `F(x⁻)`.
fn ks(law: &Noise, sorted: &[f64]) -> f64 {
    let n = sorted.len() as f64;
    let mut d: f64 = 0.0;
    let mut i = 0;
    while i < sorted.len() {
        let x = sorted[i];
        let mut j = i;
        while j < sorted.len() && sorted[j] == x {
            j += 1;
        }
        d = d.max((law.cdf(x) - j as f64 / n).abs());
        d = d.max((law.cdf(x.next_down()) - i as f64 / n).abs());
        i = j;
    }
    d
}

#[test]
fn sampling_matches_the_cdf() {
    for (seed, law) in all_cases().into_iter().enumerate() {
        let mut rng = ChaCha8Rng::seed_from_u64(100 + seed as u64);
        let mut v = vec![0.0; 100_000];
        law.fill(&mut rng, &mut v);
        // `sample` draws the same stream as `fill`.
        let mut rng2 = ChaCha8Rng::seed_from_u64(100 + seed as u64);
        assert!(v[..100].iter().all(|x| *x == law.sample(&mut rng2)));
        v.sort_by(f64::total_cmp);
        let d = ks(&law, &v);
        println!("{:<60} KS = {d:.5}", law_name(&law));
        assert!(d < 0.01, "{law:?}: KS {d}");
        // Same seed, base draws: the adversarial draw is the base draw moved up.
        let mut r1 = ChaCha8Rng::seed_from_u64(5);
        let mut r2 = ChaCha8Rng::seed_from_u64(5);
        for _ in 0..1_000 {
            let (w, x) = (base_of(&law).sample(&mut r1), law.sample(&mut r2));
            assert!(x >= w);
            assert_eq!(x, law.adversarial_map().unwrap().apply(w));
        }
    }
}

#[test]
fn quantile_inverts_the_cdf() {
    for law in all_cases() {
        for u in [
            1e-9,
            0.01,
            0.3,
            0.5,
            0.85,
            0.9,
            0.93,
            0.97,
            0.999,
            1.0 - 1e-9,
        ] {
            let x = law.quantile(u);
            // F(x) ≥ u > F(x⁻) (left-continuous inverse), to rounding.
            assert!(
                law.cdf(x) >= u - 1e-12,
                "{law:?} u={u}: F({x}) = {}",
                law.cdf(x)
            );
            assert!(
                law.cdf(x.next_down()) <= u + 1e-12,
                "{law:?} u={u}: F({x}⁻) = {}",
                law.cdf(x.next_down())
            );
        }
    }
}

#[test]
fn pdf_is_the_derivative_of_the_continuous_part() {
    for law in all_cases() {
        let k = knots(&law);
        let h = 1e-6;
        for i in 0..=200 {
            let t = -0.5 + 0.005 * i as f64 + 1.3e-4;
            if k.iter().any(|x| (t - x).abs() < 10.0 * h) {
                continue;
            }
            let fd = (law.cdf(t + h) - law.cdf(t - h)) / (2.0 * h);
            let p = law.pdf(t);
            assert!(
                (fd - p).abs() < 1e-6 * (1.0 + p),
                "{law:?} at {t}: {fd} vs {p}"
            );
        }
        // Density plus atoms integrate to one.
        let total =
            integrate(|t| law.pdf(t), &k, 4_000) + law.atoms().iter().map(|(_, m)| m).sum::<f64>();
        assert!((total - 1.0).abs() < 1e-9, "{law:?}: {total}");
    }
}

#[test]
fn integrated_cdf_is_the_integral_of_the_cdf() {
    for law in all_cases() {
        let k = knots(&law);
        for (a, b) in [(-0.4, -0.1), (-0.05, 0.12), (0.1, 0.45), (-1.5, 1.5)] {
            let mut kk: Vec<f64> = k.iter().copied().filter(|x| *x > a && *x < b).collect();
            kk.extend([a, b]);
            let num = integrate(|t| law.cdf(t), &kk, 2_000);
            let exact = law.integrated_cdf(b) - law.integrated_cdf(a);
            assert!(
                (num - exact).abs() < 1e-11,
                "{law:?} [{a}, {b}]: {num} vs {exact}"
            );
        }
        let far = 50.0;
        assert!(law.integrated_cdf(-far).abs() < 1e-12, "{law:?}");
        let mu = premise_mean(&law);
        assert!((mu - law.mean().unwrap()).abs() < 1e-15);
        assert!(
            (law.integrated_cdf(far) - far + mu).abs() < 1e-12,
            "{law:?}"
        );
    }
}

#[test]
fn w1_to_empirical_matches_numerical_integration() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut scratch = vec![];
    for law in all_cases() {
        for n in [1, 7, 30, 200] {
            let mut samples = vec![0.0; n];
            if n == 200 {
                // Draws of the law itself (ties on the atom).
                law.fill(&mut rng, &mut samples);
            } else {
                Noise::Gaussian {
                    mean: 0.0,
                    std: 0.12,
                }
                .fill(&mut rng, &mut samples);
            }
            if n == 7 {
                samples[3] = samples[1];
                // A sample exactly on the atom / the gap's ends.
                samples[5] = law.atoms().first().map_or(samples[5], |a| a.0);
            }
            let exact = w1_to_empirical(&law, &samples, &mut scratch);
            let mut s = samples.clone();
            s.sort_by(f64::total_cmp);
            let mut k = knots(&law);
            k.extend(&s);
            let emp = |t: f64| s.partition_point(|x| *x <= t) as f64 / n as f64;
            // Panels per piece: fewer when the samples already cut the line finely.
            let panels = (20_000 / (n + 9)).clamp(100, 2_000);
            let num = integrate(|t| (law.cdf(t) - emp(t)).abs(), &k, panels);
            assert!(
                (exact - num).abs() < 1e-9,
                "{law:?}, N = {n}: exact {exact} vs numerical {num}"
            );
        }
    }
}

#[test]
fn std_dev_and_w2_are_consistent() {
    for law in all_cases() {
        let m = law.mean().unwrap();
        let k = knots(&law);
        let mut kk = k.clone();
        kk.push(m);
        let var = integrate(
            |t| {
                if t >= m {
                    2.0 * (t - m) * law.sf(t)
                } else {
                    2.0 * (m - t) * law.cdf(t)
                }
            },
            &kk,
            2_000,
        );
        let sd = law.std_dev();
        assert!(
            (sd * sd - var).abs() < 1e-11,
            "{law:?}: {} vs {var}",
            sd * sd
        );
        let base = base_of(&law);
        let r = radius_of(&law);
        let w2 = base.w2_distance(&law);
        assert!(
            w2 >= r - 1e-9 && w2.is_finite(),
            "{law:?}: W2 {w2} < W1 {r}"
        );
    }
}

#[test]
fn disc_probability_matches_monte_carlo() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for law in [
        cvar_worst(gaussian(), 0.9, 0.03, Some(0.3)),
        cvar_worst(uniform(), 0.9, 0.01, Some(0.3)),
        chance_worst(uniform(), 0.1, 0.01),
    ] {
        for (d, rho) in [([0.28, 0.25], 0.1), ([0.1, 0.05], 0.2), ([0.0, 0.3], 0.15)] {
            let q = law.disc_probability_quadrature(d, rho);
            assert!(q.converged, "{law:?}: {q:?}");
            let n = 200_000;
            let hits = (0..n)
                .filter(|_| {
                    let (a, b) = (law.sample(&mut rng), law.sample(&mut rng));
                    ((d[0] - a).powi(2) + (d[1] - b).powi(2)).sqrt() < rho
                })
                .count() as f64
                / n as f64;
            let se = (q.value * (1.0 - q.value) / n as f64).sqrt().max(1e-4);
            println!(
                "{:<60} d = {d:?} ρ = {rho}: quadrature {:.6} Monte Carlo {hits:.6}",
                law_name(&law),
                q.value
            );
            assert!(
                (hits - q.value).abs() < 5.0 * se,
                "{law:?} {d:?}: {hits} vs {q:?}"
            );
            assert_eq!(law.disc_probability(d, rho), q.value);
        }
    }
}

#[test]
fn bad_parameters_are_named() {
    let bad = [
        (
            Noise::CvarWorst {
                base: Box::new(gaussian()),
                alpha: 1.0,
                radius: 0.1,
                hi: None,
            },
            "noise.alpha",
        ),
        (
            Noise::CvarWorst {
                base: Box::new(gaussian()),
                alpha: 0.9,
                radius: -0.1,
                hi: None,
            },
            "noise.radius",
        ),
        (
            // Moving all of U[-0.3, 0.3] to 0.3 costs 0.3.
            Noise::CvarWorst {
                base: Box::new(uniform()),
                alpha: 0.9,
                radius: 0.31,
                hi: Some(0.3),
            },
            "noise.radius",
        ),
        (
            Noise::CvarWorst {
                base: Box::new(gaussian()),
                alpha: 0.9,
                radius: 0.1,
                hi: Some(f64::INFINITY),
            },
            "noise.hi",
        ),
        (
            Noise::ChanceWorst {
                base: Box::new(chance_worst(gaussian(), 0.1, 0.01)),
                threshold: 0.1,
                radius: 0.01,
            },
            "noise.base",
        ),
        (
            Noise::ChanceWorst {
                base: Box::new(gaussian()),
                threshold: f64::NAN,
                radius: 0.01,
            },
            "noise.threshold",
        ),
        (
            // Cauchy: no mean, so no integrated CDF to solve through — and no
            // finite W1 to anything, so the base law itself is rejected first.
            Noise::ChanceWorst {
                base: Box::new(Noise::StudentT {
                    mean: 0.0,
                    scale: 0.1,
                    dof: 1.0,
                }),
                threshold: 0.1,
                radius: 0.01,
            },
            "noise.dof",
        ),
        (
            // E[(−0.3 − W)₊] = 0 for U[-0.3, 0.3]: nothing below to move.
            Noise::ChanceWorst {
                base: Box::new(uniform()),
                threshold: -0.3,
                radius: 0.01,
            },
            "noise.radius",
        ),
        (
            Noise::CvarWorst {
                base: Box::new(Noise::Gaussian {
                    mean: 0.0,
                    std: -1.0,
                }),
                alpha: 0.9,
                radius: 0.1,
                hi: None,
            },
            "noise.std",
        ),
    ];
    for (law, name) in bad {
        let e = law.validate().unwrap_err().to_string();
        assert!(e.contains(name), "{law:?}: {e}");
    }
    // A zero radius is the base itself.
    let id = cvar_worst(gaussian(), 0.9, 0.0, Some(0.3));
    assert!((id.cdf(0.1) - gaussian().cdf(0.1)).abs() < 1e-16);
    assert!(id.atoms().is_empty());
    let id = chance_worst(gaussian(), 0.1, 0.0);
    assert!((id.sf(0.1) - gaussian().sf(0.1)).abs() < 1e-16);
}

#[test]
fn serde_round_trip_and_kebab_tags() {
    for law in all_cases() {
        let j = serde_json::to_string(&law).unwrap();
        let back: Noise = serde_json::from_str(&j).unwrap();
        assert_eq!(back, law);
    }
    let j = serde_json::to_string(&cvar_worst(gaussian(), 0.9, 0.02, None)).unwrap();
    assert!(
        j.contains(r#""kind":"cvar-worst""#) && !j.contains("hi"),
        "{j}"
    );
    let n: Noise = serde_json::from_str(
        r#"{"kind":"chance-worst","base":{"kind":"uniform","lo":-0.3,"hi":0.3},"threshold":0.1,"radius":0.01}"#,
    )
    .unwrap();
    assert_eq!(n, chance_worst(uniform(), 0.1, 0.01));
}

#[test]
fn shifts_build_the_adversarial_laws() {
    #[derive(serde::Deserialize)]
    struct W {
        shifts: Vec<Shift>,
    }
    let w: W = toml::from_str(
        r#"shifts = [
            { kind = "cvar-worst", radius = 0.05, alpha = 0.9 },
            { kind = "cvar-worst", radius = 0.05, alpha = 0.9, hi = 0.3 },
            { kind = "chance-worst", radius = 0.05, threshold = 0.3 },
        ]"#,
    )
    .unwrap();
    let labels: Vec<String> = w.shifts.iter().map(Shift::label).collect();
    println!("{labels:?}");
    assert_eq!(
        labels,
        [
            "cvar-worst r=0.05 α=0.9",
            "cvar-worst r=0.05 α=0.9 hi=0.3",
            "chance-worst r=0.05 @0.3",
        ]
    );
    let nominal = Noise::Gaussian {
        mean: 0.0,
        std: 0.1,
    };
    for sh in &w.shifts {
        let law = sh.apply(&nominal).unwrap();
        assert!(law.is_adversarial());
        assert_eq!(base_of(&law), &nominal);
        assert!((nominal.w1_distance(&law) - 0.05).abs() < 1e-9, "{sh:?}");
    }
    // Any continuous nominal, e.g. a uniform support law.
    let u = Shift::CvarWorst {
        radius: 0.01,
        alpha: 0.9,
        hi: Some(0.3),
    }
    .apply(&uniform())
    .unwrap();
    assert_eq!(u.cdf(0.3), 1.0);
    // Infeasible radius: a named error.
    let e = Shift::ChanceWorst {
        radius: 0.5,
        threshold: -0.2,
    }
    .apply(&uniform())
    .unwrap_err();
    assert!(e.contains("noise.radius"), "{e}");
}
