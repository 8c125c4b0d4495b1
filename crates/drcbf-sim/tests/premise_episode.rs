//! The premise of the DR guarantee, checked per step in MuJoCo episodes: where the
//! controller's samples come from (`filter.samples`), a shift that starts
//! mid-episode, mass outside the declared support, and the theorem check.

use drcbf_core::filter::{FilterKind, SampleSource};
use drcbf_core::noise::Noise;
use drcbf_core::scenario::Scenario;
use drcbf_sim::episode::{load_model, run_episode, EpisodeSummary, Observer, StepView};

#[derive(Default)]
struct Premises {
    /// (time, W1 to samples, premise held)
    steps: Vec<(f64, f64, bool)>,
    /// Largest noise-free barrier value h(x, 0) of the run (closest approach).
    h_max: f64,
}

impl Observer for Premises {
    fn on_step(&mut self, v: &StepView<'_>) {
        let p = v.premise[0];
        self.steps.push((v.time_secs, p.w1_to_samples, p.holds));
        if self.steps.len() == 1 {
            self.h_max = f64::NEG_INFINITY;
        }
        self.h_max = self.h_max.max(v.diag.obstacles[0].h);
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
    let (st, pt) = run(&shifted(SampleSource::World, start), FilterKind::DrCbf);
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
    scn.filter.samples = SampleSource::World;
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

#[test]
fn physical_violations_in_mujoco_agree_with_the_sum_of_p_true() {
    // world.realise = "per-step": each step the world draws w_t and the obstacle's
    // true extent {h(x, w_t) > 0} becomes a non-colliding MuJoCo twin; a physical
    // violation is MuJoCo's signed distance from the robot to it below 0. Over the
    // steps these are independent Bernoulli trials with success P_true(x_t), so the
    // count must sit within a binomial interval of Σ P_true.
    use drcbf_core::scenario::Realise;
    let (mut count, mut expected, mut var) = (0usize, 0.0, 0.0);
    for seed in 1..=4 {
        let mut scn = Scenario::builtin("dubins", &[format!("seed={seed}")]).unwrap();
        scn.world.realise = Realise::PerStep;
        let (s, _) = run(&scn, FilterKind::Cbf);
        // The twins never touch the dynamics: the same episode as without them.
        let mut plain = scn.clone();
        plain.world.realise = Realise::Off;
        let (p, _) = run(&plain, FilterKind::Cbf);
        assert_eq!(s.path_length_m, p.path_length_m, "seed {seed}");
        assert_eq!(s.steps, p.steps, "seed {seed}");
        assert_eq!(s.realised_steps, s.steps);
        count += s.realised_violations;
        expected += s.realised_expected;
        var += s.realised_variance;
    }
    let sd = var.sqrt();
    println!(
        "cbf, 4 episodes: {count} physical violations in MuJoCo vs Σ P_true = {expected:.1} (sd {sd:.1})"
    );
    assert!(expected > 50.0, "the CBF rides the noisy band: {expected}");
    assert!(
        (count as f64 - expected).abs() <= 4.0 * sd + 1.0,
        "{count} vs {expected:.1} ± {sd:.1}"
    );
    // The DR-CBF keeps P_true tiny, and the realised obstacle is then not entered.
    let mut scn = Scenario::builtin("dubins", &[]).unwrap();
    scn.world.realise = Realise::PerStep;
    let (s, _) = run(&scn, FilterKind::DrCbf);
    println!(
        "dr-cbf: {} physical violations vs Σ P_true = {:.4}",
        s.realised_violations, s.realised_expected
    );
    assert!(s.realised_expected < 1.0);
    assert!(
        s.realised_violations as f64
            <= s.realised_expected + 4.0 * s.realised_variance.sqrt() + 1.0
    );
}

/// Dubins with a uniform nominal law U[−0.3, 0.3] inside the declared support
/// [−0.5, 0.5], the ball at α = 0.8 and ε = 0.02 (uncapped there: CVaR_0.8(U) +
/// Kε = 0.24 + 0.1 = 0.34 < 0.5), N = 1000 nominal samples (sampling gap ≈ 0.005),
/// and the world `truth`.
fn adversarial(truth: Noise) -> Scenario {
    let mut s = Scenario::builtin(
        "dubins",
        &[
            "filter.measure=wasserstein-ball".into(),
            "filter.alpha=0.8".into(),
            "filter.epsilon=0.02".into(),
            "filter.support=[-0.5, 0.5]".into(),
            "filter.n_samples=1000".into(),
        ],
    )
    .unwrap();
    s.controller_noise = Noise::Uniform { lo: -0.3, hi: 0.3 };
    s.true_noise = truth;
    s
}

#[test]
fn adversarial_truths_at_radius_eps_keep_the_theorem_and_at_two_eps_need_not() {
    let base = Box::new(Noise::Uniform { lo: -0.3, hi: 0.3 });
    // The DR-CBF on nominal samples keeps −h ≥ CVaR_0.8(P̂) + Kε ≈ 0.34. Its path
    // does not depend on the world's law (the samples are nominal), so one run
    // gives the closest approach −h_min, and the chance-worst law at a threshold
    // just beyond it moves mass across the boundary exactly where the robot is.
    let (_, p) = run(&adversarial(*base.clone()), FilterKind::DrCbf);
    let t = -p.h_max + 1e-3;
    println!(
        "closest approach: −h = {:.4}; chance-worst threshold {t:.4}",
        -p.h_max
    );
    assert!(t > 0.3 && t < 0.4, "{t}");
    let cvar_worst = |radius| Noise::CvarWorst {
        base: base.clone(),
        alpha: 0.8,
        radius,
        hi: Some(0.5),
    };
    let chance_worst = |radius| Noise::ChanceWorst {
        base: base.clone(),
        threshold: t,
        radius,
    };
    let cases = [
        // W1 to the world's own samples is the sampling gap (≈ 0.005 ≤ ε).
        (
            "true samples, cvar-worst r = ε",
            SampleSource::World,
            cvar_worst(0.02),
        ),
        (
            "true samples, chance-worst r = ε",
            SampleSource::World,
            chance_worst(0.02),
        ),
        // Nominal samples: W1 to them is ≈ r + the gap, so r = ε/2 keeps it ≤ ε.
        (
            "nominal samples, cvar-worst r = ε/2",
            SampleSource::Nominal,
            cvar_worst(0.01),
        ),
        (
            "nominal samples, chance-worst r = ε/2",
            SampleSource::Nominal,
            chance_worst(0.01),
        ),
        (
            "nominal samples, chance-worst r = 2ε",
            SampleSource::Nominal,
            chance_worst(0.04),
        ),
    ];
    let mut results = vec![];
    for (name, source, truth) in cases {
        let mut scn = adversarial(truth);
        scn.filter.samples = source;
        let (s, _) = run(&scn, FilterKind::DrCbf);
        println!(
            "{name}: premise held on {} / {} obstacle-steps, theorem violations {}, P_true > 1 − α outside the premise {}, max P_true {:.4}, W1 to samples mean {:.4}",
            s.premise_held,
            s.premise_held + s.premise_failed,
            s.theorem_violations,
            s.violations_outside_premise,
            s.max_p_violation,
            s.mean_w1_to_samples
        );
        assert_eq!(
            s.theorem_violations, 0,
            "{name}: {:?}",
            s.first_theorem_violation
        );
        results.push(s);
    }
    // Where the truth is within ε of the samples the premise holds on most of the
    // run, and the theorem is tested there.
    for s in &results[..4] {
        assert!(s.premise_held > 300, "{}", s.premise_held);
    }
    // At 2ε the chance-worst law pushes about a quarter of its mass across the
    // closest approach: P_true exceeds 1 − α = 0.2, on steps where the premise
    // fails (W1 ≈ 2ε > ε); at ε/2 the same law stays below it.
    assert!(
        results[4].max_p_violation > 0.2,
        "{}",
        results[4].max_p_violation
    );
    assert!(results[3].max_p_violation > 0.05 && results[3].max_p_violation <= 0.2);
    assert!(results[4].violations_outside_premise > 0);
}

/// With state-estimate noise the controller's `R ≤ 0` is a statement at the state
/// it read, not at the true one: the theorem is checked where the risk was
/// evaluated. The unfiltered robot drives through the obstacle's noisy rim with
/// noisy estimates, so on some steps `R(x̂) ≤ 0` while the true state is deeper
/// (`P_true(x) > 1 − α`): checked at the true state, 2 such steps were counted as
/// theorem violations. The safety metrics stay at the true state.
#[test]
fn state_noise_is_not_a_theorem_violation() {
    let scn = Scenario::builtin(
        "dubins",
        &[
            "filter.measure=wasserstein-ball".into(),
            "filter.alpha=0.8".into(),
            "filter.epsilon=0.003".into(),
            "filter.n_samples=4000".into(),
            "filter.samples=\"true\"".into(),
            "mismatch.state_noise_std=[0.2, 0.2, 0.0]".into(),
        ],
    )
    .unwrap();
    let (s, _) = run(&scn, FilterKind::None);
    println!(
        "premise held on {} steps, theorem violations {}, P_true > 1 − α outside the premise {}, max P_true {:.4}",
        s.premise_held, s.theorem_violations, s.violations_outside_premise, s.max_p_violation
    );
    assert!(s.premise_held > 50, "{}", s.premise_held);
    assert_eq!(s.theorem_violations, 0, "{:?}", s.first_theorem_violation);
    // The noise is large enough that the true state does exceed 1 − α: the test
    // would count violations if the check used the true state.
    assert!(
        s.max_p_violation > 1.0 - scn.filter.alpha,
        "{}",
        s.max_p_violation
    );
}

/// The CVaR check: where the premise holds, the world's exact CVaR of h at the
/// state the controller read is at most the ball's R, on ordinary and adversarial
/// worlds; the slack R − CVaR is the conservatism paid, here about the radius term
/// K·ε = ε/(1 − α) (an R without that term would leave the slack near 0 and below it
/// on many steps).
#[test]
fn where_the_premise_holds_the_worlds_cvar_is_below_r() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../drcbf-core/scenarios/dubins-data.toml");
    for world in [
        "true_noise={kind='gaussian', mean=0.0, std=0.1}",
        "true_noise={kind='cvar-worst', base={kind='gaussian', mean=0.0, std=0.1}, alpha=0.95, radius=0.02}",
        "true_noise={kind='student-t', mean=0.0, scale=0.08, dof=3.0}",
    ] {
        let scn = Scenario::from_file(&path, &[world.to_owned()]).expect(world);
        let shared = load_model(&scn).expect("model");
        let mut none = drcbf_sim::episode::NoObserver;
        let s = run_episode(&scn, FilterKind::DrCbf, "dr-cbf", &shared, &mut none).expect("episode");
        println!(
            "{world}: premise held {} steps, CVaR checked {} · violations {} · R − CVaR mean {:.4} min {:.4}",
            s.premise_held, s.cvar_checked_steps, s.cvar_check_violations, s.mean_cvar_slack, s.min_cvar_slack
        );
        assert!(s.cvar_checked_steps > 100, "{world}: {}", s.cvar_checked_steps);
        assert_eq!(s.cvar_checked_steps, s.premise_held, "{world}");
        assert_eq!(s.cvar_check_violations, 0, "{world}");
        assert!(s.min_cvar_slack >= 0.0, "{world}: {}", s.min_cvar_slack);
        // The slack is the radius term give or take the samples' gap to the world.
        let k_eps = scn.filter.epsilon_value() / (1.0 - scn.filter.alpha);
        assert!(
            (s.mean_cvar_slack - k_eps).abs() < 0.3 * k_eps,
            "{world}: mean slack {} vs K·ε {k_eps}",
            s.mean_cvar_slack
        );
    }
}

/// The uncertain centre's planar premise is decided by W1 bounds: at ε above
/// the upper bound it holds on the steps with R ≤ 0 (bar a few undecided), at ε
/// below the lower bound it fails, in between it stays undecided — never counted
/// as held; the theorem check holds where the premise does.
#[test]
fn the_planar_premise_is_decided_by_bounds() {
    let run_at = |eps: f64| {
        let scn = Scenario::builtin(
            "dubins",
            &[
                "obstacles=[{kind=\"uncertain-centre\", name=\"obstacle_0\", centre=[1.6, 1.4], radius=0.3}]".into(),
                "filter.measure=wasserstein-ball".into(),
                format!("filter.epsilon={eps}"),
                "filter.samples=world".into(),
                "filter.n_samples=64".into(),
                "duration_secs=4.0".into(),
            ],
        )
        .unwrap();
        run(&scn, FilterKind::DrCbf).0
    };
    for (eps, regime) in [(0.08, "held"), (0.01, "failed"), (0.045, "undecided")] {
        let s = run_at(eps);
        let all = s.premise_held + s.premise_failed + s.premise_undecided;
        let [lo, hi] = s.mean_w1_bounds.expect("planar bounds");
        println!(
            "ε = {eps}: held {} failed {} undecided {} of {all}, R > 0 on {}, mean W1 bounds [{lo:.4}, {hi:.4}]",
            s.premise_held, s.premise_failed, s.premise_undecided, s.risk_positive_steps
        );
        assert!(lo <= hi);
        assert_eq!(s.theorem_violations, 0);
        let decided_among_r_nonpositive =
            |n: usize| n as f64 / (all - s.risk_positive_steps).max(1) as f64;
        match regime {
            "held" => assert!(decided_among_r_nonpositive(s.premise_held) > 0.9, "{s:?}"),
            "failed" => assert!(
                s.premise_held == 0 && s.premise_failed as f64 > 0.95 * all as f64,
                "{s:?}"
            ),
            _ => assert!(
                decided_among_r_nonpositive(s.premise_undecided) > 0.5 && s.premise_held < all / 10,
                "{s:?}"
            ),
        }
    }
}

/// Records, per step where the premise held, `|CVaR_world − R|` relative to
/// `1 + |R|`, and the smallest W1 of the law played to the samples.
#[derive(Default)]
struct Tightness {
    held: usize,
    worst_gap: f64,
    /// Smallest W1 from the law played to the samples (the radius, every step).
    min_w1: Option<f64>,
}

impl Observer for Tightness {
    fn on_step(&mut self, v: &StepView<'_>) {
        for (p, o) in v.premise.iter().zip(&v.diag.obstacles) {
            self.min_w1 = Some(
                self.min_w1
                    .map_or(p.w1_to_samples, |m| m.min(p.w1_to_samples)),
            );
            if p.holds {
                self.held += 1;
                let gap = (p.cvar_world - o.risk).abs() / (1.0 + o.risk.abs());
                self.worst_gap = self
                    .worst_gap
                    .max(if gap.is_nan() { f64::INFINITY } else { gap });
            }
        }
    }
}

/// At `r = ε` the sample-worst world attains the ball's bound: the world's CVaR
/// equals R (to 1e-9) at every step where the premise held — so an R understated
/// by any amount would fail the CVaR check there — for every sample source, on
/// additive and on scaled (noisy-rim) noise, with the noise realised in MuJoCo.
/// The chance-worst world in the same ball pushes `P_true` up to, never past, 1 − α.
#[test]
fn the_sample_worst_world_attains_r_at_radius_epsilon() {
    let rim = "obstacles=[{kind='noisy-rim', name='obstacle', centre=[1.5, 1.5], radius=0.5, sigma0=1.0, sigma1=0.5, band=1.0}]";
    let cases: [(&str, &[&str]); 4] = [
        ("nominal samples", &[]),
        ("world samples", &["filter.samples='world'"]),
        ("window samples", &["filter.samples='window'"]),
        ("noisy rim (scaled)", &[rim, "world.realise='off'"]),
    ];
    let mut worst_all: f64 = 0.0;
    for (what, extra) in cases {
        for kind in ["sample-worst", "sample-chance-worst"] {
            let mut sets: Vec<String> = vec![
                "filter.measure=wasserstein-ball".into(),
                "filter.epsilon=0.05".into(),
                "world.realise='per-step'".into(),
                format!("world.adversary={{kind='{kind}', radius=0.05}}"),
            ];
            sets.extend(extra.iter().map(|s| s.to_string()));
            let scn = Scenario::builtin("dubins", &sets).expect(what);
            let shared = load_model(&scn).expect("model");
            let mut obs = Tightness::default();
            let s = run_episode(&scn, FilterKind::DrCbf, "dr-cbf", &shared, &mut obs).expect(what);
            println!(
                "{what}, {kind}: premise held {} of {} steps · CVaR checked {} · violations {} · worst |CVaR_world − R|/(1 + |R|) {:e} · max P_true where held {:?} · theorem violations {}",
                s.premise_held,
                s.premise_held + s.premise_failed,
                s.cvar_checked_steps,
                s.cvar_check_violations,
                obs.worst_gap,
                s.max_p_premise_held,
                s.theorem_violations
            );
            assert!(obs.held > 300, "{what}: {} held", obs.held);
            // The adversary played on every step: its law is r from the samples.
            let w1 = obs.min_w1.expect("steps");
            assert!(
                w1 > 0.05 * (1.0 - 1e-12) && w1 <= 0.05,
                "{what}, {kind}: W1 {w1}"
            );
            assert_eq!(s.cvar_checked_steps, s.premise_held, "{what}");
            assert_eq!(s.cvar_check_violations, 0, "{what}");
            assert_eq!(s.theorem_violations, 0, "{what}");
            let p_held = s.max_p_premise_held.expect("held");
            assert!(p_held <= 0.05 + 1e-9, "{what}: {p_held}");
            if kind == "sample-worst" {
                assert!(
                    obs.worst_gap <= 1e-9,
                    "{what}: CVaR_world − R off by {:e}",
                    obs.worst_gap
                );
                worst_all = worst_all.max(obs.worst_gap);
            } else {
                // Every atom below the threshold within reach is moved across: the
                // world comes within a step's reach of the promise.
                assert!(p_held > 0.04, "{what}: max P_true where held {p_held}");
            }
        }
    }
    println!("worst |CVaR_world − R| / (1 + |R|) over all sample-worst steps: {worst_all:e}");
}
