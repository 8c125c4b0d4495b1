//! The premise of the DR guarantee, checked per step in MuJoCo episodes: where the
//! controller's samples come from (`filter.samples`), a shift that starts
//! mid-episode, mass outside the declared support, and the theorem check.
#![cfg(feature = "mujoco")]

use drcbf::episode::{load_model, run_episode, EpisodeSummary, Observer, StepView};
use drcbf::filter::{FilterKind, SampleSource};
use drcbf::noise::Noise;
use drcbf::scenario::Scenario;

#[derive(Default)]
struct Premises {
    /// (time, W1 to samples, premise held)
    steps: Vec<(f64, f64, bool)>,
}

impl Observer for Premises {
    fn on_step(&mut self, v: &StepView<'_>) {
        let p = v.premise[0];
        self.steps.push((v.time_secs, p.w1_to_samples, p.holds));
    }
}

impl Premises {
    /// Fraction of steps in `[from, to)` with the premise held, and their count.
    fn held(&self, from: f64, to: f64) -> (f64, usize) {
        let inside: Vec<bool> = self
            .steps
            .iter()
            .filter(|(t, _, _)| *t >= from && *t < to)
            .map(|s| s.2)
            .collect();
        let n = inside.len();
        (
            inside.iter().filter(|h| **h).count() as f64 / n.max(1) as f64,
            n,
        )
    }
    fn max_w1(&self, from: f64, to: f64) -> f64 {
        self.steps
            .iter()
            .filter(|(t, _, _)| *t >= from && *t < to)
            .map(|s| s.1)
            .fold(0.0, f64::max)
    }
}

/// Dubins with the uncapped ball (ε = 0.05) and a mean shift of +0.15 from
/// `start` s on: W1 between the shifted law and the nominal is 0.15 > ε.
fn shifted(source: SampleSource, start: f64) -> Scenario {
    let mut s = Scenario::builtin(
        "dubins",
        &[
            "filter.measure=wasserstein-ball".into(),
            "filter.epsilon=0.05".into(),
        ],
    )
    .unwrap();
    s.filter.samples = source;
    s.shift_start_secs = start;
    s.true_noise = Noise::Gaussian {
        mean: 0.15,
        std: 0.1,
    };
    s
}

fn run(scn: &Scenario, kind: FilterKind) -> (EpisodeSummary, Premises) {
    let shared = load_model(scn).unwrap();
    let mut p = Premises::default();
    let s = run_episode(scn, kind, kind.as_str(), &shared, &mut p).unwrap();
    (s, p)
}

#[test]
fn a_window_lags_behind_a_mid_episode_shift_and_recovers() {
    let start = 2.0;
    let (s, p) = run(&shifted(SampleSource::Window, start), FilterKind::DrCbf);
    let before = p.held(1.0, start);
    let after = p.held(start, start + 0.5);
    let late = p.held(start + 1.5, 1e9);
    println!(
        "window: premise held {:.2} of {} steps in [1, 2) s, {:.2} of {} in [2, 2.5) s (max W1 {:.3}), {:.2} of {} from 3.5 s; outcome {:?}",
        before.0, before.1, after.0, after.1, p.max_w1(start, start + 0.5), late.0, late.1, s.outcome
    );
    assert!(before.1 > 50 && before.0 > 0.9, "{before:?}");
    // Right after the shift the window still holds mostly pre-shift values: W1 to
    // the new law is ≈ (1 − k/N)·0.15 > ε for the first ~2N/3 steps.
    assert!(after.1 > 40 && after.0 == 0.0, "{after:?}");
    assert!(p.max_w1(start, start + 0.5) > 0.1);
    // Once N = 100 post-shift values are in (1 s), W1 is back to the sampling gap.
    assert!(late.1 > 50 && late.0 > 0.9, "{late:?}");
    assert_eq!(s.theorem_violations, 0, "{:?}", s.first_theorem_violation);
}

#[test]
fn true_samples_follow_the_shift_at_once_and_nominal_ones_never() {
    let start = 2.0;
    let (st, pt) = run(&shifted(SampleSource::True, start), FilterKind::DrCbf);
    let (sn, pn) = run(&shifted(SampleSource::Nominal, start), FilterKind::DrCbf);
    // The world's own draws are within the sampling gap of it at once; R itself
    // jumps by ≈ 0.15 with them and the row brings it back below 0 at rate κ, so
    // the whole premise (which needs R ≤ 0 too) holds again a little later.
    let window: Vec<f64> = pt
        .steps
        .iter()
        .filter(|(t, _, _)| *t >= start && *t < start + 0.5)
        .map(|s| s.1)
        .collect();
    let gap_ok = window.iter().filter(|w1| **w1 <= 0.05).count();
    let true_late = pt.held(start + 1.0, 1e9);
    let nominal_after = pn.held(start, 1e9);
    println!(
        "true: W1 ≤ ε on {gap_ok} of {} steps in [2, 2.5) s, premise held {:.2} of {} from 3 s; nominal: {:.2} of {} after 2 s",
        window.len(),
        true_late.0, true_late.1, nominal_after.0, nominal_after.1
    );
    assert!(
        window.len() > 40 && gap_ok * 10 >= window.len() * 9,
        "{gap_ok}"
    );
    assert!(true_late.1 > 50 && true_late.0 > 0.9, "{true_late:?}");
    // The nominal model's samples stay ≈ 0.15 away from the shifted world.
    assert_eq!(nominal_after.0, 0.0, "{nominal_after:?}");
    assert!(pn.max_w1(start, 1e9) > 0.1);
    for s in [&st, &sn] {
        assert_eq!(s.theorem_violations, 0, "{:?}", s.first_theorem_violation);
    }
}

#[test]
fn mass_outside_the_support_fails_the_premise_and_is_not_counted() {
    // The capped ball (support [−0.5, 0.5]) against a world N(0.4, 0.1²): 16 % of
    // its mass lies above 0.5, outside the set of laws the ball describes. The
    // DR-CBF keeps R = h + 0.5 ≤ 0, yet P_true = P(w > −h) reaches ≈ 0.16 > 1 − α
    // near the obstacle: a failure of the premise, not of the theorem.
    let mut scn = Scenario::builtin(
        "dubins",
        &[
            "filter.measure=wasserstein-ball".into(),
            "filter.epsilon=0.05".into(),
            "filter.support=[-0.5, 0.5]".into(),
        ],
    )
    .unwrap();
    scn.filter.samples = SampleSource::True;
    scn.true_noise = Noise::Gaussian {
        mean: 0.4,
        std: 0.1,
    };
    let (s, _) = run(&scn, FilterKind::DrCbf);
    println!(
        "outside the support: premise held {} / failed {}, P_true > 1 − α outside the premise {}, theorem violations {}, max P_true {:.4}, max mass outside {:.4}",
        s.premise_held,
        s.premise_failed,
        s.violations_outside_premise,
        s.theorem_violations,
        s.max_p_violation,
        s.max_mass_outside_support
    );
    assert_eq!(s.premise_held, 0);
    assert!(s.max_mass_outside_support > 0.15);
    assert!(s.max_p_violation > 0.05, "{}", s.max_p_violation);
    assert!(s.violations_outside_premise > 0);
    assert_eq!(s.theorem_violations, 0);
    // The premise on the support (the world's law clamped onto [−0.5, 0.5] is
    // within ε of the clamped samples) does hold, and with it the weaker bound
    // P_true ≤ 1 − α + P(w ∉ support).
    println!(
        "premise on the support held {}, bound violations {}",
        s.premise_on_support_held, s.support_bound_violations
    );
    assert!(s.premise_on_support_held > 100);
    assert_eq!(s.support_bound_violations, 0);
}
