use super::*;
use crate::risk::{estimate, EvalPath, RiskInput};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn setup(measure: Measure, n: usize, source: SampleSource) -> BaselineSetup {
    BaselineSetup::new(measure, n, source, SampleRefresh::PerStep, Noise::default()).unwrap()
}

/// The sample-var check over many independent draws at a fixed state: the
/// misses stay within the binomial limit, and no step with the premise held,
/// no miss and R ≤ 0 has P_true > 1 − α.
#[test]
fn sample_var_misses_stay_within_the_binomial_limit() {
    let world = Noise::Laplace {
        mean: 0.0,
        scale: 0.1,
    };
    let (alpha, delta, n) = (0.9, 0.1, 60);
    let measure = Measure::SampleVar { alpha, delta };
    let s = setup(measure, n, SampleSource::World);
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut check = BaselineCheck::new(s.name());
    let mut w = vec![0.0; n];
    for step in 0..5000 {
        // States on both sides of the boundary.
        let h0 = -0.5 + 0.0001 * step as f64;
        world.fill(&mut rng, &mut w);
        let c: Vec<f64> = w.iter().map(|x| h0 + x).collect();
        let r = estimate(&measure, &RiskInput::new(&c), EvalPath::ClosedForm)
            .unwrap()
            .value;
        let p = world.sf(-h0);
        let st = s.step(&world, Some((h0, 1.0)), r, p, 1e-9);
        assert_eq!(st.state, PremiseState::Held);
        check.add(&st);
    }
    assert_eq!(check.theorem_violations, 0);
    assert!(check.misses > 0.0, "{check:?}");
    assert!(
        !check.coverage_violated(),
        "{check:?} limit {}",
        check.miss_limit()
    );
    assert!(check.promised_misses <= delta * 5000.0);
    // Nominal samples from a law other than the world's: the premise fails.
    let other = setup(measure, n, SampleSource::Nominal);
    let st = other.step(&world, Some((-0.3, 1.0)), -0.1, 0.0, 1e-9);
    assert_eq!(st.state, PremiseState::Failed);
    // 2-D noise: undecided.
    assert_eq!(
        s.step(&world, None, -0.1, 0.0, 1e-9).state,
        PremiseState::Undecided
    );
}

/// A sample-var that selected a rank too low (k − 10) misses far more often than
/// promised: the coverage check fails, so it can.
#[test]
fn a_rank_too_low_fails_the_coverage_check() {
    let world = Noise::default();
    let (alpha, delta, n) = (0.9, 0.05, 100);
    let s = setup(Measure::SampleVar { alpha, delta }, n, SampleSource::World);
    let k = baselines::sample_var_rank(n, alpha, delta).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let mut check = BaselineCheck::new(s.name());
    let mut w = vec![0.0; n];
    for _ in 0..2000 {
        world.fill(&mut rng, &mut w);
        w.sort_by(f64::total_cmp);
        let wrong = w[k - 1 - 10];
        check.add(&s.step(&world, Some((-1.0, 1.0)), -1.0 + wrong, 0.0, 1e-9));
    }
    assert!(check.coverage_violated(), "{check:?}");
}

/// Conformal: the summed exact miss probabilities stay within their limit over
/// independent draws; a quantile one rank too low (k − 3) at N = 19 exceeds it.
#[test]
fn conformal_coverage_holds_and_a_low_rank_is_caught() {
    let world = Noise::StudentT {
        mean: 0.0,
        scale: 0.1,
        dof: 4.0,
    };
    let (alpha, n) = (0.9, 19);
    let measure = Measure::Conformal { alpha };
    let s = setup(measure, n, SampleSource::World);
    let k = baselines::conformal_rank(n, alpha).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let (mut good, mut bad) = (
        BaselineCheck::new("conformal"),
        BaselineCheck::new("conformal"),
    );
    let mut w = vec![0.0; n];
    for _ in 0..20_000 {
        world.fill(&mut rng, &mut w);
        let r = estimate(&measure, &RiskInput::new(&w), EvalPath::ClosedForm)
            .unwrap()
            .value;
        good.add(&s.step(&world, Some((0.0, 1.0)), r, 0.0, 1e-9));
        w.sort_by(f64::total_cmp);
        bad.add(&s.step(&world, Some((0.0, 1.0)), w[k - 1 - 3], 0.0, 1e-9));
    }
    assert!(!good.coverage_violated(), "{good:?} {}", good.miss_limit());
    assert!(bad.coverage_violated(), "{bad:?} {}", bad.miss_limit());
}

/// The exact rows: with the world's moments, ρ* ≤ 0 never has P_true > 1 − α
/// (Cantelli for every law; the Gaussian form only for a Gaussian world, where it
/// is tight), and a Gaussian form under a heavy-tailed world fails its premise.
#[test]
fn exact_rows_hold_and_the_gaussian_premise_names_its_law() {
    let alpha = 0.95;
    let gauss = Noise::default();
    let t3 = Noise::StudentT {
        mean: 0.0,
        scale: 0.1,
        dof: 3.0,
    };
    for (measure, law) in [
        (Measure::Moment { alpha }, &t3),
        (Measure::Moment { alpha }, &gauss),
        (Measure::Gaussian { alpha }, &gauss),
    ] {
        let s = setup(measure, 100, SampleSource::World);
        let mut check = BaselineCheck::new(s.name());
        for i in 0..400 {
            let h0 = -1.2 + 0.003 * i as f64;
            let p = law.sf(-h0);
            check.add(&s.step(law, Some((h0, 1.0)), h0, p, 1e-9));
        }
        assert_eq!(check.held, 400);
        assert!(check.exact_rows > 10, "{check:?}");
        assert_eq!(check.exact_row_violations, 0, "{measure:?} {law:?}");
    }
    // Gaussian form, Student-t world: the premise fails, and at its exact row's
    // boundary P_true exceeds 1 − α (the t tail at Φ⁻¹(0.95)·sd is heavier).
    let s = setup(Measure::Gaussian { alpha }, 100, SampleSource::World);
    let z = baselines::gaussian_score(alpha);
    let h0 = -z * t3.std_dev();
    let st = s.step(&t3, Some((h0, 1.0)), h0, t3.sf(-h0), 1e-9);
    assert_eq!(st.state, PremiseState::Failed);
    assert!(t3.sf(-h0) < 1.0 - alpha || !st.exact_row);
}

/// Against a law an adversary built from the step's samples: the order
/// statistics' and the Gaussian form's premises fail (the samples are no draws
/// of it, it is no Gaussian), and the moment bound's exact row — the played law's
/// own moments — is never violated, over laws pushed to the chance-worst in the
/// ball (Cantelli holds for every law).
#[test]
fn against_a_played_law_only_the_moment_premise_holds_and_its_rows_are_never_violated() {
    use crate::noise::{DiscreteLaw, SampleAdversary};
    let alpha = 0.95;
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let (mut law, mut scratch) = (DiscreteLaw::default(), Vec::new());
    let moment = setup(Measure::Moment { alpha }, 100, SampleSource::World);
    let mut check = BaselineCheck::new(moment.name());
    let mut w = vec![0.0; 100];
    for step in 0..3000 {
        let h0 = -0.9 + 0.0003 * step as f64;
        Noise::default().fill(&mut rng, &mut w);
        let r = (step % 3) as f64 * 0.05;
        SampleAdversary::SampleChanceWorst { radius: r }.law_into(
            &w,
            alpha,
            (h0, 1.0),
            None,
            &mut law,
            &mut scratch,
        );
        let p = law.sf(-h0);
        let st = moment.step_played(&law, Some((h0, 1.0)), -1.0, p, 1e-9);
        assert_eq!(st.state, PremiseState::Held);
        let (m, sd) = law.mean_and_std();
        let direct = h0 + m + (alpha / (1.0 - alpha)).sqrt() * sd;
        assert!((st.exact_risk - direct).abs() < 1e-12);
        check.add(&st);
    }
    assert!(check.exact_rows > 500, "{check:?}");
    assert_eq!(check.exact_row_violations, 0, "{check:?}");
    for m in [
        Measure::Gaussian { alpha },
        Measure::Conformal { alpha },
        Measure::SampleVar { alpha, delta: 0.05 },
    ] {
        let st =
            setup(m, 100, SampleSource::World).step_played(&law, Some((0.0, 1.0)), -1.0, 0.0, 1e-9);
        assert_eq!(st.state, PremiseState::Failed, "{m:?}");
    }
}
