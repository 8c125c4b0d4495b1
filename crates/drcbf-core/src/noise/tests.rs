use super::*;
use rand::SeedableRng;

#[test]
fn normal_cdf_matches_known_values() {
    assert!((normal_cdf(0.0) - 0.5).abs() < 1e-9);
    assert!((normal_cdf(1.644_853_626_951_472) - 0.95).abs() < 2e-7);
    assert!((normal_cdf(-2.326_347_874) - 0.01).abs() < 1e-8);
}

#[test]
fn student_t_cdf_matches_known_values() {
    // t_{0.975, 5} = 2.570581836
    assert!((student_t_cdf(2.570_581_836, 5.0) - 0.975).abs() < 1e-8);
    // ν = 1 is Cauchy: F(1) = 3/4
    assert!((student_t_cdf(1.0, 1.0) - 0.75).abs() < 1e-10);
    assert!((student_t_cdf(0.0, 3.0) - 0.5).abs() < 1e-12);
}

#[test]
fn w1_of_mean_shift_is_the_shift() {
    let p = Noise::Gaussian {
        mean: 0.0,
        std: 0.1,
    };
    let q = Noise::Gaussian {
        mean: 0.07,
        std: 0.1,
    };
    assert!((p.w1_distance(&q) - 0.07).abs() < 1e-6);
}

#[test]
fn w1_of_scale_inflation_matches_closed_form() {
    // W1(N(0,s1), N(0,s2)) = |s1 − s2|·E|Z| = |s1 − s2|·√(2/π)
    let p = Noise::Gaussian {
        mean: 0.0,
        std: 0.1,
    };
    let q = Noise::Gaussian {
        mean: 0.0,
        std: 0.25,
    };
    let expect = 0.15 * (2.0 / std::f64::consts::PI).sqrt();
    assert!((p.w1_distance(&q) - expect).abs() < 1e-6);
}

#[test]
fn sampling_matches_cdf() {
    let laws = [
        Noise::Gaussian {
            mean: 0.1,
            std: 0.2,
        },
        Noise::Laplace {
            mean: 0.0,
            scale: 0.1,
        },
        Noise::StudentT {
            mean: 0.0,
            scale: 0.1,
            dof: 4.0,
        },
        Noise::Uniform { lo: -0.3, hi: 0.2 },
        Noise::Mixture {
            mean1: 0.0,
            std1: 0.1,
            mean2: 0.3,
            std2: 0.05,
            weight: 0.2,
        },
    ];
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    for law in laws {
        law.validate().unwrap();
        let n = 40_000;
        let t = 0.05;
        let hits = (0..n).filter(|_| law.sample(&mut rng) <= t).count();
        let emp = hits as f64 / n as f64;
        // 5 binomial standard errors.
        assert!(
            (emp - law.cdf(t)).abs() < 5.0 * (0.25 / n as f64).sqrt(),
            "{law:?}"
        );
        assert!((law.cdf(t) + law.sf(t) - 1.0).abs() < 1e-9);
    }
}

fn all_laws() -> Vec<Noise> {
    vec![
        Noise::Gaussian {
            mean: 0.1,
            std: 0.2,
        },
        Noise::Laplace {
            mean: 0.05,
            scale: 0.1,
        },
        Noise::StudentT {
            mean: -0.02,
            scale: 0.1,
            dof: 4.0,
        },
        Noise::StudentT {
            mean: 0.0,
            scale: 0.1,
            dof: 1.5,
        },
        Noise::Uniform { lo: -0.3, hi: 0.2 },
        Noise::Mixture {
            mean1: 0.0,
            std1: 0.1,
            mean2: 0.3,
            std2: 0.05,
            weight: 0.2,
        },
    ]
}

#[test]
fn gauss_legendre_is_exact_to_degree_19() {
    let q = gauss_legendre(&|x: f64| x.powi(18) + x.powi(19), -1.0, 1.0);
    assert!((q - 2.0 / 19.0).abs() < 1e-14, "{q}");
    let q = gauss_legendre(&|_| 1.0, 0.0, 3.0);
    assert!((q - 3.0).abs() < 1e-14);
}

#[test]
fn pdf_is_the_derivative_of_the_cdf() {
    for law in all_laws() {
        let kinks = law.kinks();
        let h = 1e-6;
        for i in 0..=120 {
            let t = -0.6 + 0.01 * i as f64 + 1.3e-3;
            if kinks.iter().any(|k| (t - k).abs() < 10.0 * h) {
                continue;
            }
            let fd = (law.cdf(t + h) - law.cdf(t - h)) / (2.0 * h);
            let p = law.pdf(t);
            assert!(
                (fd - p).abs() < 1e-6 * (1.0 + p),
                "{law:?} at {t}: fd {fd} vs pdf {p}"
            );
        }
    }
}

#[test]
fn quantile_inverts_the_cdf() {
    for law in all_laws() {
        for u in [1e-12, 1e-4, 0.1, 0.5, 0.77, 0.999, 1.0 - 1e-10] {
            let t = law.quantile(u);
            // Compare in the tail that was solved (sf above the median).
            let (got, want) = if u > 0.5 {
                (law.sf(t), 1.0 - u)
            } else {
                (law.cdf(t), u)
            };
            assert!(
                (got - want).abs() < 1e-10 * want + 1e-15,
                "{law:?} u={u}: {got} vs {want}"
            );
        }
    }
}

#[test]
fn gaussian_disc_closed_forms() {
    // Centred: P(‖σz‖ < ρ) = 1 − exp(−ρ²/(2σ²)).
    let p = gaussian_disc_probability(0.3, 0.2, [0.3, 0.3], 0.25);
    let e = -(-(0.25f64 * 0.25) / (2.0 * 0.04)).exp_m1();
    assert!((p - e).abs() < 1e-15, "{p} vs {e}");
    // Degenerate σ = 0: the indicator; far away: 0; deep inside: 1.
    assert_eq!(gaussian_disc_probability(0.0, 0.0, [0.1, 0.0], 0.2), 1.0);
    assert_eq!(gaussian_disc_probability(0.0, 0.0, [0.3, 0.0], 0.2), 0.0);
    assert_eq!(gaussian_disc_probability(0.0, 0.1, [10.0, 0.0], 0.2), 0.0);
    assert_eq!(gaussian_disc_probability(0.0, 0.01, [0.0, 0.0], 1.0), 1.0);
}

#[test]
fn gaussian_series_matches_quadrature() {
    let law = Noise::Gaussian {
        mean: 0.05,
        std: 0.1,
    };
    for d in [
        [0.0, 0.0],
        [0.3, -0.2],
        [0.5, 0.05],
        [0.9, 0.7],
        [-1.5, 0.3],
        [3.0, 3.0],
    ] {
        for rho in [0.05, 0.3, 0.6, 2.0] {
            let s = gaussian_disc_probability(0.05, 0.1, d, rho);
            let q = law.disc_probability_quadrature(d, rho);
            assert!(q.converged && q.error < 1e-10, "{d:?} {rho}: {q:?}");
            assert!((s - q.value).abs() < 1e-12, "{d:?} {rho}: {s} vs {q:?}");
        }
    }
}

#[test]
fn disc_quadrature_converges_for_every_law() {
    for law in all_laws() {
        for d in [[0.0, 0.0], [0.4, -0.1], [0.55, 0.05], [1.0, 1.0]] {
            let q = law.disc_probability_quadrature(d, 0.5);
            assert!(q.converged && q.error < 1e-10, "{law:?} {d:?}: {q:?}");
            assert!((0.0..=1.0).contains(&q.value));
        }
    }
}

#[test]
fn w2_closed_form_and_numeric_agree() {
    let p = Noise::Gaussian {
        mean: 0.0,
        std: 0.1,
    };
    let q = Noise::Gaussian {
        mean: 0.05,
        std: 0.2,
    };
    let exact = p.w2_distance(&q);
    assert!((exact - (0.05f64 * 0.05 + 0.01).sqrt()).abs() < 1e-15);
    // The same pair as one-component mixtures goes through the quadrature.
    let pm = Noise::Mixture {
        mean1: 0.0,
        std1: 0.1,
        mean2: 0.0,
        std2: 0.1,
        weight: 0.0,
    };
    let qm = Noise::Mixture {
        mean1: 0.05,
        std1: 0.2,
        mean2: 0.05,
        std2: 0.2,
        weight: 0.5,
    };
    let num = pm.w2_distance(&qm);
    assert!((num - exact).abs() < 1e-9 * exact, "{num} vs {exact}");
    // Uniform pair: W2 of a translation is the shift.
    let u1 = Noise::Uniform { lo: 0.0, hi: 1.0 };
    let u2 = Noise::Uniform { lo: 0.0, hi: 2.0 };
    // F⁻¹(u) = u vs 2u: W2² = ∫ u² du = 1/3.
    assert!((u1.w2_distance(&u2) - (1.0f64 / 3.0).sqrt()).abs() < 1e-9);
    let t = Noise::StudentT {
        mean: 0.0,
        scale: 1.0,
        dof: 2.0,
    };
    assert!(t.w2_distance(&p).is_infinite());
}

#[test]
fn w1_iid2_translation_is_exact() {
    for (a, b) in [
        (
            Noise::Laplace {
                mean: 0.0,
                scale: 0.1,
            },
            Noise::Laplace {
                mean: -0.04,
                scale: 0.1,
            },
        ),
        (
            Noise::Uniform { lo: -0.3, hi: 0.2 },
            Noise::Uniform { lo: -0.2, hi: 0.3 },
        ),
    ] {
        let w = a.w1_distance_iid2(&b);
        let delta = (a.mean().unwrap() - b.mean().unwrap()).abs();
        assert_eq!(w.kind, W1Kind::Exact);
        assert!((w.upper - std::f64::consts::SQRT_2 * delta).abs() < 1e-12);
    }
}

#[test]
fn bad_parameters_are_named() {
    let e = Noise::Gaussian {
        mean: 0.0,
        std: -1.0,
    }
    .validate()
    .unwrap_err();
    assert!(e.to_string().contains("noise.std"));
    let e = Noise::Mixture {
        mean1: 0.0,
        std1: 1.0,
        mean2: 0.0,
        std2: 1.0,
        weight: 2.0,
    }
    .validate()
    .unwrap_err();
    assert!(e.to_string().contains("noise.weight"));
}

/// `CVaR_α` by quadrature of the quantile function: `(1/(1−α)) ∫_α^1 F⁻¹(u) du`
/// (midpoints, fine enough near 1 by a change of variable).
fn cvar_by_quadrature(law: &Noise, alpha: f64) -> f64 {
    let n = 20_000;
    let mut s = 0.0;
    for i in 0..n {
        // u = 1 − (1 − α)(1 − v)², dense near u = 1 where F⁻¹ grows.
        let v = (i as f64 + 0.5) / n as f64;
        let u = 1.0 - (1.0 - alpha) * (1.0 - v) * (1.0 - v);
        let du = (1.0 - alpha) * 2.0 * (1.0 - v) / n as f64;
        s += law.quantile(u) * du;
    }
    s / (1.0 - alpha)
}

#[test]
fn cvar_upper_is_exact_for_every_law_kind() {
    // Closed forms: Gaussian μ + σ φ(z)/(1 − α).
    let g = Noise::Gaussian {
        mean: 0.1,
        std: 0.2,
    };
    let z: f64 = 1.6448536269514722; // Φ⁻¹(0.95)
    let closed = 0.1 + 0.2 * (-z * z / 2.0).exp() / (2.0 * std::f64::consts::PI).sqrt() / 0.05;
    assert!(
        (g.cvar_upper(0.95) - closed).abs() < 1e-9,
        "{}",
        g.cvar_upper(0.95)
    );
    // Uniform: the midpoint of the upper tail.
    let u = Noise::Uniform { lo: -1.0, hi: 1.0 };
    assert!((u.cvar_upper(0.9) - 0.9).abs() < 1e-9);
    let base = Noise::Gaussian {
        mean: 0.0,
        std: 0.1,
    };
    let laws = [
        g.clone(),
        Noise::Laplace {
            mean: 0.0,
            scale: 0.07,
        },
        Noise::StudentT {
            mean: 0.0,
            scale: 0.08,
            dof: 3.0,
        },
        Noise::Mixture {
            mean1: 0.0,
            std1: 0.1,
            mean2: 0.3,
            std2: 0.05,
            weight: 0.1,
        },
        Noise::CvarWorst {
            base: Box::new(base.clone()),
            alpha: 0.95,
            radius: 0.02,
            hi: None,
        },
        Noise::CvarWorst {
            base: Box::new(base.clone()),
            alpha: 0.9,
            radius: 0.02,
            hi: Some(0.25),
        },
        Noise::ChanceWorst {
            base: Box::new(base.clone()),
            threshold: 0.2,
            radius: 0.01,
        },
    ];
    for law in &laws {
        for alpha in [0.5, 0.9, 0.95, 0.99] {
            let exact = law.cvar_upper(alpha);
            let quad = cvar_by_quadrature(law, alpha);
            assert!(
                (exact - quad).abs() < 2e-4 * (1.0 + quad.abs()),
                "{law:?} at α = {alpha}: {exact} vs quadrature {quad}"
            );
        }
    }
    // The CVaR-worst law at level α raises the CVaR by exactly radius/(1 − α).
    let r = 0.02;
    let worst = Noise::CvarWorst {
        base: Box::new(base.clone()),
        alpha: 0.95,
        radius: r,
        hi: None,
    };
    let gain = worst.cvar_upper(0.95) - base.cvar_upper(0.95);
    assert!((gain - r / 0.05).abs() < 1e-9, "{gain}");
    assert!(Noise::StudentT {
        mean: 0.0,
        scale: 1.0,
        dof: 1.0
    }
    .cvar_upper(0.9)
    .is_nan());
}

#[test]
fn a_translated_law_is_its_translation_and_an_adversarial_law_has_none() {
    let laws = [
        Noise::Gaussian {
            mean: 0.1,
            std: 0.2,
        },
        Noise::Laplace {
            mean: -0.1,
            scale: 0.05,
        },
        Noise::StudentT {
            mean: 0.0,
            scale: 0.1,
            dof: 4.0,
        },
        Noise::Uniform { lo: -0.2, hi: 0.3 },
    ];
    for law in &laws {
        let moved = law.translated(0.25).expect("a law with a location");
        let d = law.translation_to(&moved).expect("the same shape");
        assert!((d - 0.25).abs() < 1e-15, "{law:?}: {d}");
    }
    let g = &laws[0];
    assert!((g.w1_distance(&g.translated(0.25).unwrap()) - 0.25).abs() < 1e-12);
    let adversarial = Noise::CvarWorst {
        base: Box::new(laws[0].clone()),
        alpha: 0.9,
        radius: 0.1,
        hi: None,
    };
    assert!(adversarial.translated(0.1).is_none());
}

#[test]
#[allow(clippy::excessive_precision)] // 20-digit references, rounded by the parser
fn student_t_matches_high_precision_values_at_any_dof() {
    // F_ν(t) from the regularised incomplete beta at 400 digits (mpmath), the
    // Gaussian limit past ν = 1e20; ν = 1e20 gave sf(0.3·10) = 0.5 and ν = 1e12 a
    // relative error of 2e-3 before the large-ν expansion.
    let cdf: [(f64, f64, f64); 56] = [
        (3.0, -30.0, 0.00004067640213581979727),
        (3.0, -8.0, 0.0020382887938927341222),
        (3.0, -3.0, 0.028834442811218654289),
        (3.0, -0.5, 0.32572398242407549722),
        (3.0, 0.2, 0.57286483537686052338),
        (3.0, 1.7, 0.90615467922329496),
        (3.0, 5.0, 0.99230378096334884951),
        (1e3, -30.0, 7.6873437220217411056e-142),
        (1e3, -8.0, 1.7133307411957371987e-15),
        (1e3, -3.0, 0.0013833545221190962321),
        (1e3, -0.5, 0.30859254041693740732),
        (1e3, 0.2, 0.57923937783801199767),
        (1e3, 1.7, 0.95527905652037998315),
        (1e3, 5.0, 0.99999966163718176757),
        (1e5, -30.0, 3.6892684361111168436e-197),
        (1e5, -8.0, 6.2869599381281867931e-16),
        (1e5, -3.0, 0.001350230442032359595),
        (1e5, -0.5, 0.30853808882720901947),
        (1e5, 0.2, 0.5792595060971637508),
        (1e5, 1.7, 0.95543298237566855124),
        (1e5, 5.0, 0.99999971286491606792),
        (1e7, -30.0, 5.0073068454089001109e-198),
        (1e7, -8.0, 6.2216174014033925245e-16),
        (1e7, -3.0, 0.0013499013555185806256),
        (1e7, -0.5, 0.30853754422700754196),
        (1e7, 0.2, 0.57925970740568104053),
        (1e7, 1.7, 0.9554345216927933015),
        (1e7, 5.0, 0.99999971334359624957),
        (1e9, -30.0, 4.9077098439837308162e-198),
        (1e9, -8.0, 6.2209671422273817033e-16),
        (1e9, -3.0, 0.0013498980648689578339),
        (1e9, -0.5, 0.30853753878099710366),
        (1e9, 0.2, 0.57925970941876880296),
        (1e9, 1.7, 0.95543453708597032335),
        (1e9, 5.0, 0.99999971334837980242),
        (1e12, -30.0, 4.9067149229646631569e-198),
        (1e12, -8.0, 6.2209605808397365353e-16),
        (1e12, -3.0, 0.0013498980316633333897),
        (1e12, -0.5, 0.30853753872604190657),
        (1e12, 0.2, 0.57925970943908268882),
        (1e12, 1.7, 0.95543453724130147388),
        (1e12, 5.0, 0.99999971334842807249),
        (1e16, -30.0, 4.9067139272477686971e-198),
        (1e16, -8.0, 6.2209605742724409188e-16),
        (1e16, -3.0, 0.0013498980316300978505),
        (1e16, -0.5, 0.30853753872598690186),
        (1e16, 0.2, 0.57925970943910302101),
        (1e16, 1.7, 0.95543453724145694496),
        (1e16, 5.0, 0.9999997133484281208),
        (1e300, -30.0, 4.9067139271481870595e-198),
        (1e300, -8.0, 6.2209605742717841235e-16),
        (1e300, -3.0, 0.0013498980316300945267),
        (1e300, -0.5, 0.30853753872598689636),
        (1e300, 0.2, 0.57925970943910302304),
        (1e300, 1.7, 0.95543453724145696051),
        (1e300, 5.0, 0.99999971334842812081),
    ];
    // Relative error: 1e-10 for probabilities above 1e-12, 1e-7 in the far tails
    // (where the incomplete beta's ln Γ differences lose
    // digits at ν ≈ 1e7).
    for (dof, t, want) in cdf {
        let got = student_t_cdf(t, dof);
        let rel = (got - want).abs() / want;
        let tol = if want > 1e-12 { 1e-10 } else { 1e-7 };
        assert!(
            rel < tol,
            "dof {dof:e}, t {t}: {got:e} vs {want:e} (relative {rel:e})"
        );
    }
    // ln of the normalising constant, ln Γ((ν+1)/2) − ln Γ(ν/2) − ½ ln νπ.
    let ln_norm: [(f64, f64); 8] = [
        (3.0, -1.0008888496235097104),
        (1e3, -0.91918853316300612511),
        (1e5, -0.91894103320467270011),
        (1e7, -0.91893855820467274178),
        (1e9, -0.91893853345467274178),
        (1e12, -0.91893853320492274178),
        (1e16, -0.91893853320467276678),
        (1e300, -0.91893853320467274178),
    ];
    for (dof, want) in ln_norm {
        let got = special::student_t_ln_norm(dof);
        assert!(
            (got - want).abs() < 1e-12 * want.abs(),
            "dof {dof:e}: {got} vs {want}"
        );
    }
    // What a user saw: the law's sf at huge ν is the Gaussian's (at ν = 1e300 the
    // premise judge read P_true = 0.5 and reported 749 false theorem violations).
    let huge = Noise::StudentT {
        mean: 0.0,
        scale: 0.1,
        dof: 1e300,
    };
    assert!(
        (huge.sf(0.3)
            / Noise::Gaussian {
                mean: 0.0,
                std: 0.1
            }
            .sf(0.3)
            - 1.0)
            .abs()
            < 1e-12
    );
    assert_eq!(huge.label(), "student-t mean=0 scale=0.1 dof=1e300");
    let law = Noise::StudentT {
        mean: 0.0,
        scale: 0.1,
        dof: 1e20,
    };
    let gauss = Noise::Gaussian {
        mean: 0.0,
        std: 0.1,
    };
    assert!(
        (law.sf(0.3) - gauss.sf(0.3)).abs() < 1e-17,
        "{} vs {}",
        law.sf(0.3),
        gauss.sf(0.3)
    );
    assert!(
        (law.pdf(0.05) - gauss.pdf(0.05)).abs() < 1e-13,
        "{} vs {}",
        law.pdf(0.05),
        gauss.pdf(0.05)
    );
}

#[test]
fn laws_whose_parameters_would_overflow_are_refused_naming_them() {
    // A mean of 1e308 passed, W1 overflowed to 0, the premise "held" and every step
    // was reported a theorem violation.
    let cases = [
        (
            Noise::Gaussian {
                mean: 1e308,
                std: 0.1,
            },
            "noise.mean",
        ),
        (
            Noise::Gaussian {
                mean: 0.0,
                std: 1e200,
            },
            "noise.std",
        ),
        (
            Noise::Gaussian {
                mean: 0.0,
                std: 1e-200,
            },
            "noise.std",
        ),
        (
            Noise::Laplace {
                mean: 0.0,
                scale: 1e300,
            },
            "noise.scale",
        ),
        (
            Noise::StudentT {
                mean: -1e250,
                scale: 0.1,
                dof: 3.0,
            },
            "noise.mean",
        ),
        (Noise::Uniform { lo: 0.0, hi: 1e300 }, "noise.hi"),
    ];
    for (law, key) in cases {
        let e = law
            .validate()
            .expect_err(&format!("{law:?} must be refused"));
        assert!(
            e.to_string().contains(key) && e.to_string().contains("1e100"),
            "{e}"
        );
    }
    // The bound itself is a law that computes: W1 and sf stay finite.
    let wide = Noise::Gaussian {
        mean: 1e100,
        std: 1e100,
    };
    wide.validate().unwrap();
    let w1 = wide.w1_distance(&Noise::Gaussian {
        mean: 0.0,
        std: 1e100,
    });
    assert!(
        w1.is_finite() && (w1 - 1e100).abs() < 1e-6 * 1e100,
        "{w1:e}"
    );
}
