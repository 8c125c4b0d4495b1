//! A MuJoCo Dubins episode's control steps after warm-up allocate nothing: the
//! loop steps the filter into an episode-owned output (`step_into`,
//! `step_with_sampler_into`) and the plant into a reused control report
//! (`Plant::advance_into`, delayed controls cycling their buffers), keeps the nominal
//! input and the realised distances in reused buffers, and its metrics in preallocated
//! state. A counting global allocator (`drcbf_testkit::alloc`) sees every
//! heap allocation of the test's thread; the observer reads the count once per step,
//! so a step's allocations are those between two consecutive `on_step` calls (the
//! whole loop body: filter, metrics, MuJoCo substeps).

use drcbf_core::filter::FilterKind;
use drcbf_core::scenario::Scenario;
use drcbf_sim::episode::{load_model, run_episode, Observer, Outcome, StepView};

use drcbf_testkit::alloc::{allocations, count};

// Every allocation of a counting thread is counted (drcbf_testkit::alloc).
#[global_allocator]
static GLOBAL: drcbf_testkit::alloc::Counting = drcbf_testkit::alloc::Counting;

/// The allocation count at each step (capacity reserved up front, so recording
/// allocates nothing).
struct PerStep(Vec<usize>);

impl Observer for PerStep {
    fn on_step(&mut self, _view: &StepView<'_>) {
        if self.0.len() < self.0.capacity() {
            self.0.push(allocations());
        }
    }
}

/// Allocations of each step after the first `warm` ones.
fn per_step(scn: &Scenario, kind: FilterKind, warm: usize) -> (Vec<usize>, Outcome) {
    let shared = load_model(scn).expect("model");
    let mut obs = PerStep(Vec::with_capacity(scn.n_steps() + 1));
    let (summary, _) = count(|| run_episode(scn, kind, kind.as_str(), &shared, &mut obs));
    let summary = summary.expect("episode");
    let deltas = obs.0.windows(2).skip(warm).map(|w| w[1] - w[0]).collect();
    (deltas, summary.outcome)
}

#[test]
fn dubins_episode_steps_allocate_nothing_after_warm_up() {
    let base = Scenario::builtin("dubins", &[]).expect("scenario");
    let window =
        Scenario::builtin("dubins", &["filter.samples=\"window\"".into()]).expect("scenario");
    let truth = Scenario::builtin("dubins", &["filter.samples=\"true\"".into()]).expect("scenario");
    let delayed =
        Scenario::builtin("dubins", &["mismatch.control_delay_steps=3".into()]).expect("scenario");
    let adversary = Scenario::builtin(
        "dubins",
        &[
            "filter.measure=\"wasserstein-ball\"".into(),
            "filter.epsilon=0.05".into(),
            "world.adversary={kind=\"sample-worst\", radius=0.05}".into(),
        ],
    )
    .expect("scenario");
    let chance = Scenario::builtin(
        "dubins",
        &[
            "filter.samples=\"window\"".into(),
            "world.adversary={kind=\"sample-chance-worst\", radius=0.01}".into(),
        ],
    )
    .expect("scenario");
    for (name, scn, kind) in [
        ("cbf", &base, FilterKind::Cbf),
        ("dr-cbf, sample-worst world", &adversary, FilterKind::DrCbf),
        (
            "dr-cbf, window samples, sample-chance-worst world",
            &chance,
            FilterKind::DrCbf,
        ),
        ("dr-cbf", &base, FilterKind::DrCbf),
        ("dr-cbf, window samples", &window, FilterKind::DrCbf),
        ("dr-cbf, true samples", &truth, FilterKind::DrCbf),
        ("dr-cbf, control delay 3", &delayed, FilterKind::DrCbf),
    ] {
        let (deltas, outcome) = per_step(scn, kind, 5);
        assert_eq!(outcome, Outcome::Goal, "{name}");
        assert!(deltas.len() > 100, "{name}: only {} steps", deltas.len());
        let total: usize = deltas.iter().sum();
        let first = deltas.iter().position(|&d| d > 0);
        eprintln!("{name}: {total} allocations over {} steps after warm-up (first at {first:?}), max per step {:?}", deltas.len(), deltas.iter().max());
        // Before the loop stepped into its own buffers: 7 per step (nominal samples),
        // 8 (window or true samples); before `advance_into`, 2 (the control report).
        assert_eq!(
            total,
            0,
            "{name}: {total} allocations over {} steps after warm-up, the first at step {first:?}",
            deltas.len(),
        );
    }
}
