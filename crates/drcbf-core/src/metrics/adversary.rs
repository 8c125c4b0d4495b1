//! A world that answers the controller's samples ([`SampleAdversary`]): the laws
//! it plays each step (the premise judges them, [`crate::premise::PremiseJudge`]).

use crate::filter::SafetyFilter;
use crate::noise::{DiscreteLaw, SampleAdversary};

/// Writes into `out` (one law per obstacle) the laws `adversary` plays against the
/// step `filter` just took at the state it read, `observed`: each built from that
/// obstacle's samples of the step, at the filter's level `alpha`, with the support's
/// upper end `hi` as the cap. `out` keeps its buffers from step to step.
pub fn play_adversary(
    adversary: SampleAdversary,
    filter: &SafetyFilter,
    observed: &[f64],
    (alpha, hi): (f64, Option<f64>),
    out: &mut Vec<DiscreteLaw>,
    scratch: &mut Vec<f64>,
) {
    let barriers = filter.barriers();
    out.resize_with(barriers.len(), DiscreteLaw::default);
    for (j, (b, law)) in barriers.iter().zip(out.iter_mut()).enumerate() {
        let h0 = b.value(observed, &[0.0, 0.0]);
        let sigma = b.noise_entry(observed).rising_scale().unwrap_or(0.0);
        adversary.law_into(filter.samples(j), alpha, (h0, sigma), hi, law, scratch);
    }
}
