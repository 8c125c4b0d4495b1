//! Exact `P_true(h > 0)` of the uncertain-centre barrier and the 2-D W1 shift.
//!
//! * [`Noise::disc_probability`] (non-central χ² series for Gaussian noise,
//!   Gauss–Legendre quadrature otherwise) against a seeded Monte Carlo of 2·10⁶
//!   2-D draws counted with the barrier's own `h(x, w) > 0`, within 5 binomial
//!   standard errors, for every noise kind, at points inside, on the rim of and
//!   outside the disc;
//! * the Gaussian series against the quadrature to 1e-9;
//! * the 2-D W1: exact `√2·|δ|` for a mean shift, and the upper/lower bounds
//!   around the known isotropic-Gaussian scale-inflation value
//!   `(k − 1)σ·√(π/2)`.

use drcbf_core::barrier::BarrierSpec;
use drcbf_core::noise::{gaussian_disc_probability, Noise, W1Kind, DISC_QUADRATURE_TOL};
use drcbf_core::scenario::Scenario;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

const CENTRE: [f64; 2] = [1.0, -0.5];
const RADIUS: f64 = 0.4;

fn laws() -> Vec<(&'static str, Noise)> {
    vec![
        (
            "gaussian-centred",
            Noise::Gaussian {
                mean: 0.0,
                std: 0.1,
            },
        ),
        (
            "gaussian-shifted",
            Noise::Gaussian {
                mean: 0.07,
                std: 0.12,
            },
        ),
        (
            // Narrow: at the rim λ/2 = (0.4/0.002)²/2 = 2·10⁴ > 10⁴, so
            // `disc_probability` takes the quadrature there.
            "gaussian-narrow",
            Noise::Gaussian {
                mean: 0.001,
                std: 0.002,
            },
        ),
        (
            "laplace",
            Noise::Laplace {
                mean: 0.02,
                scale: 0.1,
            },
        ),
        (
            "student-t",
            Noise::StudentT {
                mean: 0.0,
                scale: 0.08,
                dof: 3.0,
            },
        ),
        (
            "uniform",
            Noise::Uniform {
                lo: -0.25,
                hi: 0.15,
            },
        ),
        (
            "mixture",
            Noise::Mixture {
                mean1: 0.0,
                std1: 0.08,
                mean2: 0.25,
                std2: 0.05,
                weight: 0.3,
            },
        ),
    ]
}

/// Positions `p` (state `(x, y, θ)`): inside, on the rim, outside.
fn points() -> Vec<(&'static str, [f64; 3])> {
    let (c, r) = (CENTRE, RADIUS);
    let s = std::f64::consts::FRAC_1_SQRT_2;
    vec![
        ("inside", [c[0] + 0.1, c[1] - 0.15, 0.0]),
        ("centre", [c[0], c[1], 0.0]),
        ("rim", [c[0] + r * s, c[1] + r * s, 0.0]),
        ("rim-axis", [c[0] - r, c[1], 0.0]),
        ("outside", [c[0] + 0.45, c[1] + 0.2, 0.0]),
        ("far", [c[0] - 0.8, c[1] + 0.3, 0.0]),
    ]
}

#[test]
fn exact_p_true_matches_large_monte_carlo() {
    let barrier = BarrierSpec::UncertainCentre {
        name: "u".into(),
        centre: CENTRE,
        radius: RADIUS,
    }
    .build()
    .expect("valid barrier");
    let n = 2_000_000usize;
    let mut buf = vec![0.0; 2 * n];
    for (k, (name, law)) in laws().into_iter().enumerate() {
        law.validate().expect("valid law");
        let mut rng = ChaCha8Rng::seed_from_u64(0x00c0_ffee + k as u64);
        law.fill(&mut rng, &mut buf);
        for (where_, x) in points() {
            let hits = buf
                .chunks_exact(2)
                .filter(|w| barrier.value(&x, w) > 0.0)
                .count();
            let emp = hits as f64 / n as f64;
            let d = [x[0] - CENTRE[0], x[1] - CENTRE[1]];
            let exact = law.disc_probability(d, RADIUS);
            let se = (exact * (1.0 - exact)).max(1.0 / n as f64).sqrt() / (n as f64).sqrt();
            let z = (emp - exact) / se;
            println!("{name:>16} {where_:>8}: exact {exact:.6e}  MC {emp:.6e}  ({z:+.2} se)");
            assert!(z.abs() < 5.0, "{name} {where_}: exact {exact} vs MC {emp}");
            if !matches!(law, Noise::Gaussian { .. }) {
                let q = law.disc_probability_quadrature(d, RADIUS);
                assert!(q.converged, "{name} {where_}: {q:?}");
                assert!(
                    q.error <= 10.0 * DISC_QUADRATURE_TOL,
                    "{name} {where_}: {q:?}"
                );
            }
        }
    }
}

#[test]
fn gaussian_series_matches_quadrature() {
    let mut worst = 0.0_f64;
    for (mean, std) in [(0.0, 0.1), (0.07, 0.12), (-0.3, 0.5), (0.0, 0.02)] {
        let law = Noise::Gaussian { mean, std };
        for dx in [-1.2, -0.41, -0.2, 0.0, 0.13, 0.4, 0.75, 2.0] {
            for dy in [-0.6, 0.0, 0.29, 1.1] {
                for rho in [0.01, 0.1, 0.4, 1.0, 3.0] {
                    let s = gaussian_disc_probability(mean, std, [dx, dy], rho);
                    let q = law.disc_probability_quadrature([dx, dy], rho);
                    assert!(q.converged, "{q:?}");
                    let e = (s - q.value).abs();
                    worst = worst.max(e);
                    assert!(
                        e < 1e-9,
                        "N({mean},{std}²) d=({dx},{dy}) ρ={rho}: series {s} vs quadrature {q:?}"
                    );
                }
            }
        }
    }
    println!("max |series − quadrature| = {worst:.3e}");
}

#[test]
fn quadrature_handles_kinks_of_laplace_and_uniform() {
    // Points placed so that the kinks (Laplace location, uniform ends) cut the
    // circle at awkward angles, plus discs much wider / narrower than the law.
    // (law, its non-smooth points), for the reference's panel ends.
    let laws = [
        (
            Noise::Laplace {
                mean: 0.0,
                scale: 0.05,
            },
            vec![0.0],
        ),
        (Noise::Uniform { lo: -0.1, hi: 0.3 }, vec![-0.1, 0.3]),
    ];
    for (law, kinks) in laws {
        for d in [
            [0.0, 0.0],
            [0.1, 0.3],
            [0.29, -0.1],
            [0.5, 0.5],
            [-0.02, 0.41],
        ] {
            for rho in [0.03, 0.2, 0.41, 2.0] {
                let q = law.disc_probability_quadrature(d, rho);
                assert!(q.converged && q.error < 1e-10, "{law:?} {d:?} {rho}: {q:?}");
                // Independent reference: the un-substituted integral in w₁,
                // ∫ f(w₁)[F(d₂ + s) − F(d₂ − s)] dw₁, by the midpoint rule on a
                // fine grid, with panel ends at the law's kinks (so a jump of the
                // uniform density does not sit inside a cell).
                let (a, b) = (d[0] - rho, d[0] + rho);
                let mut ends = vec![a, b];
                ends.extend(kinks.iter().copied().filter(|k| *k > a && *k < b));
                ends.sort_by(f64::total_cmp);
                let mut r = 0.0;
                for seg in ends.windows(2) {
                    let m = 200_000;
                    let h = (seg[1] - seg[0]) / m as f64;
                    for i in 0..m {
                        let w1 = seg[0] + (i as f64 + 0.5) * h;
                        let s = (rho * rho - (w1 - d[0]).powi(2)).max(0.0).sqrt();
                        r += law.pdf(w1) * (law.cdf(d[1] + s) - law.cdf(d[1] - s)) * h;
                    }
                }
                assert!(
                    (r - q.value).abs() < 1e-6,
                    "{law:?} {d:?} {rho}: quadrature {} vs midpoint {r}",
                    q.value
                );
            }
        }
    }
}

fn centre_scenario(controller: Noise, truth: Noise) -> Scenario {
    let mut s = Scenario::builtin("dubins", &[]).expect("builtin");
    s.obstacles = vec![BarrierSpec::UncertainCentre {
        name: "u".into(),
        centre: CENTRE,
        radius: RADIUS,
    }];
    s.controller_noise = controller;
    s.true_noise = truth;
    s
}

#[test]
fn w1_2d_of_a_mean_shift_is_sqrt2_delta() {
    let delta = 0.07;
    let p = Noise::Gaussian {
        mean: 0.0,
        std: 0.1,
    };
    let q = Noise::Gaussian {
        mean: delta,
        std: 0.1,
    };
    let scn = centre_scenario(p.clone(), q.clone());
    let w = scn.shift_w1();
    println!(
        "mean shift δ = {delta}: 2-D W1 = {w:.12} (√2·δ = {:.12}), 1-D W1 = {:.12}",
        std::f64::consts::SQRT_2 * delta,
        p.w1_distance(&q)
    );
    assert_eq!(scn.shift_w1_kind(), W1Kind::Exact);
    assert!((w - std::f64::consts::SQRT_2 * delta).abs() < 1e-15);
    // Student-t and mixture translations too.
    let t0 = Noise::StudentT {
        mean: 0.0,
        scale: 0.1,
        dof: 4.0,
    };
    let t1 = Noise::StudentT {
        mean: -0.05,
        scale: 0.1,
        dof: 4.0,
    };
    let b = t0.w1_distance_iid2(&t1);
    assert_eq!(b.kind, W1Kind::Exact);
    assert!((b.upper - std::f64::consts::SQRT_2 * 0.05).abs() < 1e-15);
    // A scalar-noise scenario keeps the 1-D distance.
    let mut one_d = centre_scenario(p.clone(), q.clone());
    one_d.obstacles = vec![BarrierSpec::Circle {
        name: "c".into(),
        centre: CENTRE,
        radius: RADIUS,
    }];
    assert!((one_d.shift_w1() - delta).abs() < 1e-6);
    assert_eq!(one_d.shift_w1_kind(), W1Kind::Exact);
}

#[test]
fn w1_2d_bounds_bracket_isotropic_scale_inflation() {
    let sigma = 0.1;
    for k in [1.5, 2.0, 3.0] {
        let p = Noise::Gaussian {
            mean: 0.0,
            std: sigma,
        };
        let q = Noise::Gaussian {
            mean: 0.0,
            std: k * sigma,
        };
        let truth = (k - 1.0) * sigma * (std::f64::consts::PI / 2.0).sqrt();
        let b = p.w1_distance_iid2(&q);
        let scn = centre_scenario(p.clone(), q.clone());
        println!(
            "σ → {k}σ: lower {:.6} ≤ true {truth:.6} ≤ upper {:.6} (shift_w1 {:.6}, {:?})",
            b.lower,
            b.upper,
            scn.shift_w1(),
            scn.shift_w1_kind()
        );
        assert_eq!(b.kind, W1Kind::UpperBound);
        assert_eq!(scn.shift_w1_kind(), W1Kind::UpperBound);
        assert!(b.upper >= truth && b.lower <= truth);
        assert!((scn.shift_w1() - b.upper).abs() < 1e-15);
        // The bound here is √2·W2₁ = √2 (k − 1)σ.
        assert!((b.upper - std::f64::consts::SQRT_2 * (k - 1.0) * sigma).abs() < 1e-12);
        // The same scale change spelled as mixtures goes through the numerical W2.
        let pm = Noise::Mixture {
            mean1: 0.0,
            std1: sigma,
            mean2: 0.0,
            std2: sigma,
            weight: 0.5,
        };
        let qm = Noise::Mixture {
            mean1: 0.0,
            std1: k * sigma,
            mean2: 0.0,
            std2: k * sigma,
            weight: 0.5,
        };
        let bm = pm.w1_distance_iid2(&qm);
        assert!((bm.upper - b.upper).abs() < 1e-8, "{bm:?} vs {b:?}");
        assert!(bm.upper >= truth && bm.lower <= truth);
    }
}

#[test]
fn w1_2d_bounds_are_ordered_for_mixed_pairs() {
    let nominal = Noise::Gaussian {
        mean: 0.0,
        std: 0.1,
    };
    for (name, truth) in laws() {
        let b = nominal.w1_distance_iid2(&truth);
        println!(
            "N(0, 0.1²) → {name:>16}: lower {:.6}  upper {:.6}  {:?}  (1-D W1 {:.6})",
            b.lower,
            b.upper,
            b.kind,
            nominal.w1_distance(&truth)
        );
        assert!(b.lower <= b.upper + 1e-12, "{name}: {b:?}");
        // Projecting onto one coordinate is 1-Lipschitz, so W1 in ℝ² is at least the
        // 1-D W1; the product of the two 1-D quantile couplings costs at most twice it.
        let w1 = nominal.w1_distance(&truth);
        assert!(b.lower >= w1 - 1e-12, "{name}: {b:?} vs 1-D W1 {w1}");
        assert!(b.upper <= 2.0 * w1 + 1e-9, "{name}: {b:?} vs 1-D W1 {w1}");
    }
}

/// `violation_probability` routes the uncertain centre to the exact law.
#[test]
fn violation_probability_uses_the_exact_disc_law() {
    use drcbf_core::premise::violation_probability;
    let barrier = BarrierSpec::UncertainCentre {
        name: "u".into(),
        centre: CENTRE,
        radius: RADIUS,
    }
    .build()
    .expect("valid barrier");
    for (_, law) in laws() {
        for (_, x) in points() {
            let d = [x[0] - CENTRE[0], x[1] - CENTRE[1]];
            let p = violation_probability(barrier.as_ref(), &x, &law, &[]);
            assert_eq!(p, law.disc_probability(d, RADIUS));
        }
    }
}
