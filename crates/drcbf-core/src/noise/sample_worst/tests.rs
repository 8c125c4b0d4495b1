use super::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

fn draws(rng: &mut ChaCha8Rng, n: usize) -> Vec<f64> {
    (0..n)
        .map(|_| {
            let z: f64 = StandardNormal.sample(rng);
            0.1 * z
        })
        .collect()
}

/// Mean of the top `1 − α` of equal-weight samples, the edge one in part, by
/// sorting: independent of [`DiscreteLaw::cvar_upper`].
fn cvar_sorted(samples: &[f64], alpha: f64) -> f64 {
    let mut s = samples.to_vec();
    s.sort_by(|a, b| b.total_cmp(a));
    let n = s.len() as f64;
    let tail = (1.0 - alpha) * n;
    let full = tail.floor() as usize;
    let mut acc: f64 = s[..full].iter().sum();
    if full < s.len() {
        acc += (tail - full as f64) * s[full];
    }
    acc / tail
}

#[test]
fn w1_to_samples_equals_the_sorted_pairing_for_equal_weights() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut scratch = Vec::new();
    for n in [1, 2, 7, 50] {
        let a = draws(&mut rng, n);
        let b = draws(&mut rng, n);
        let mut law = DiscreteLaw::default();
        law.set_empirical(&a);
        let (mut sa, mut sb) = (a.clone(), b.clone());
        sa.sort_by(f64::total_cmp);
        sb.sort_by(f64::total_cmp);
        let direct: f64 = sa.iter().zip(&sb).map(|(x, y)| (x - y).abs()).sum::<f64>() / n as f64;
        let got = law.w1_to_samples(&b, &mut scratch);
        assert!((got - direct).abs() < 1e-14, "n = {n}: {got} vs {direct}");
        assert!(law.w1_to_samples(&a, &mut scratch) < 1e-15);
    }
}

#[test]
fn the_cvar_adversary_spends_its_radius_and_raises_the_cvar_by_r_over_one_minus_alpha() {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let mut scratch = Vec::new();
    let mut law = DiscreteLaw::with_capacity(200);
    let mut worst: f64 = 0.0;
    for trial in 0..300 {
        let n = [10, 33, 100, 200][trial % 4];
        let alpha = [0.9, 0.95, 0.5, 0.97][trial % 4];
        let r = 0.001 + 0.1 * (trial as f64 / 300.0);
        let s = draws(&mut rng, n);
        SampleAdversary::SampleWorst { radius: r }.law_into(
            &s,
            alpha,
            (0.0, 1.0),
            None,
            &mut law,
            &mut scratch,
        );
        let w1 = law.w1_to_samples(&s, &mut scratch);
        assert!(w1 <= r, "W1 {w1} above r {r}");
        assert!((w1 - r).abs() < 1e-12, "trial {trial}: W1 {w1} vs r {r}");
        let total: f64 = law.atoms().map(|(_, p)| p).sum();
        assert!((total - 1.0).abs() < 1e-12);
        let want = cvar_sorted(&s, alpha) + r / (1.0 - alpha);
        let got = law.cvar_upper(alpha);
        worst = worst.max((got - want).abs());
        assert!((got - want).abs() < 1e-10, "trial {trial}: {got} vs {want}");
        assert!(law
            .atoms()
            .collect::<Vec<_>>()
            .windows(2)
            .all(|w| w[0].0 <= w[1].0));
    }
    eprintln!("worst |CVaR − (CVaR_N + r/(1 − α))| = {worst:e}");
}

#[test]
fn a_support_cap_keeps_the_law_on_it_and_inside_the_ball() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut scratch = Vec::new();
    let mut law = DiscreteLaw::default();
    let s: Vec<f64> = draws(&mut rng, 100)
        .iter()
        .map(|v| v.clamp(-0.2, 0.2))
        .collect();
    SampleAdversary::SampleWorst { radius: 0.05 }.law_into(
        &s,
        0.9,
        (0.0, 1.0),
        Some(0.2),
        &mut law,
        &mut scratch,
    );
    assert_eq!(law.mass_outside(-0.2, 0.2), 0.0);
    assert!(law.w1_to_samples(&s, &mut scratch) <= 0.05);
    // The cap binds: the tail sits at hi.
    assert!((law.cvar_upper(0.9) - 0.2).abs() < 1e-12);
}

#[test]
fn the_chance_adversary_is_the_best_transport_across_the_threshold() {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let mut scratch = Vec::new();
    let mut law = DiscreteLaw::default();
    for trial in 0..200 {
        let n = 20 + trial % 50;
        let s = draws(&mut rng, n);
        let h0 = -0.15 + 0.001 * trial as f64;
        let sigma = 0.5 + (trial % 3) as f64;
        let r = 0.002 * (1 + trial % 10) as f64;
        SampleAdversary::SampleChanceWorst { radius: r }.law_into(
            &s,
            0.95,
            (h0, sigma),
            None,
            &mut law,
            &mut scratch,
        );
        let t = -h0 / sigma;
        assert!(law.w1_to_samples(&s, &mut scratch) <= r);
        let p = law.sf(t);
        // Greedy by distance, independently: move sorted gaps until r is spent.
        let mut below: Vec<f64> = s.iter().filter(|&&v| v <= t).map(|v| t - v).collect();
        below.sort_by(f64::total_cmp);
        let (mut left, mut moved) = (r, 0.0);
        for d in below {
            let c = d / n as f64;
            if c <= left {
                left -= c;
                moved += 1.0 / n as f64;
            } else {
                moved += left / d;
                break;
            }
        }
        let base = s.iter().filter(|&&v| v > t).count() as f64 / n as f64;
        assert!(
            (p - (base + moved)).abs() < 1e-9,
            "trial {trial}: {p} vs {}",
            base + moved
        );
        // Moved mass sits at the least f64 above the threshold.
        let lowest_above = law
            .atoms()
            .map(|a| a.0)
            .filter(|&v| v > t)
            .fold(f64::INFINITY, f64::min);
        assert!(moved == 0.0 || lowest_above == t.next_up());
    }
}

#[test]
fn no_radius_or_a_falling_h_leaves_the_samples() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut scratch = Vec::new();
    let s = draws(&mut rng, 30);
    let mut empirical = DiscreteLaw::default();
    empirical.set_empirical(&s);
    let mut law = DiscreteLaw::default();
    for adv in [
        SampleAdversary::SampleWorst { radius: 0.0 },
        SampleAdversary::SampleChanceWorst { radius: 0.0 },
    ] {
        adv.law_into(&s, 0.9, (0.0, 1.0), None, &mut law, &mut scratch);
        assert_eq!(law, empirical);
    }
    SampleAdversary::SampleWorst { radius: 0.1 }.law_into(
        &s,
        0.9,
        (0.0, 0.0),
        None,
        &mut law,
        &mut scratch,
    );
    assert_eq!(law, empirical);
    assert!(SampleAdversary::SampleWorst { radius: -1.0 }
        .validate()
        .is_err());
    assert!(SampleAdversary::SampleChanceWorst { radius: f64::NAN }
        .validate()
        .is_err());
}

#[test]
fn draws_follow_the_weights() {
    let mut law = DiscreteLaw::default();
    law.set_empirical(&[0.0, 1.0]);
    SampleAdversary::SampleChanceWorst { radius: 0.125 }.law_into(
        &[0.0, 1.0],
        0.9,
        (-0.5, 1.0),
        None,
        &mut law,
        &mut Vec::new(),
    );
    // Half of the atom at 0 moved to 0.5⁺: P(W > 0.5) = 0.75.
    assert!((law.sf(0.5) - 0.75).abs() < 1e-12);
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let n = 40_000;
    let above = (0..n).filter(|_| law.sample(&mut rng) > 0.5).count() as f64 / n as f64;
    assert!((above - 0.75).abs() < 4.0 * (0.75f64 * 0.25 / n as f64).sqrt());
}

/// A window an adversary fed before: 10 distinct values over a span of 4.9 (the
/// atoms it moved to earlier thresholds), threshold 4.733 (`h₀` of a step of
/// `dubins`, window samples, `sample-chance-worst` r = 0.05). The W1 sum's
/// rounding (1e-17) exceeded what a one-ulp trim of the budget removed, every try,
/// and the law fell back to the samples' own: W1 = 0, no adversary on that step.
#[test]
fn a_wide_window_of_repeated_values_still_spends_the_radius() {
    let counts = [
        (-0.2658736514250279, 2),
        (-0.08342834925120064, 53),
        (-0.016125872260219172, 16),
        (0.03281641967702653, 5),
        (0.05650985225072637, 16),
        (3.0417430760772746, 4),
        (4.358641579628467, 1),
        (4.366850333581211, 1),
        (4.494988701782734, 1),
        (4.62625586955747, 1),
    ];
    let mut s: Vec<f64> = counts
        .iter()
        .flat_map(|&(v, n)| std::iter::repeat_n(v, n))
        .collect();
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let mut scratch = Vec::new();
    let mut law = DiscreteLaw::default();
    let mut fewest: f64 = 1.0;
    for trial in 0..50 {
        // The same values in another order, as the window holds them.
        for k in (1..s.len()).rev() {
            s.swap(k, rand::Rng::random_range(&mut rng, 0..=k));
        }
        let h0 = -4.733148757002793 + 0.01 * trial as f64;
        for adv in [
            SampleAdversary::SampleChanceWorst { radius: 0.05 },
            SampleAdversary::SampleWorst { radius: 0.05 },
        ] {
            adv.law_into(&s, 0.95, (h0, 1.0), None, &mut law, &mut scratch);
            let w1 = law.w1_to_samples(&s, &mut scratch);
            assert!(w1 <= 0.05, "trial {trial}: {w1}");
            fewest = fewest.min(w1 / 0.05);
        }
    }
    assert!(
        fewest > 1.0 - 1e-12,
        "a law spent only {fewest} of its radius"
    );
}
