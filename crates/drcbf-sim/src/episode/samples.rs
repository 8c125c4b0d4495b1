//! The noise of an episode other than the controller's own draws: the samples
//! handed to the filter (fresh draws from the world's law, or the window of
//! observed values) and the world's realised noise each step.

use std::collections::VecDeque;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use drcbf_core::filter::{SafetyFilter, SampleSource, Sampler, SamplerError};
use drcbf_core::noise::{DiscreteLaw, Noise};
use drcbf_core::scenario::Scenario;

/// The controller's samples when they do not come from its own model: fresh draws
/// from the world's law (`true`), or the last N observed noise values (`window`).
pub(super) struct EpisodeSamples {
    /// Per obstacle: `N × noise_dim` buffer handed to the filter.
    sets: Vec<Vec<f64>>,
    /// Per obstacle: observed noise values, newest last, at most `N × noise_dim`.
    window: Vec<VecDeque<f64>>,
    dims: Vec<usize>,
    /// Window length in values, `N × noise_dim`.
    caps: Vec<usize>,
    /// This step's realised noise per obstacle (`noise_dim` values).
    pub(super) current: Vec<Vec<f64>>,
    nominal: Noise,
    /// Draws for `true` and the window's warm-up.
    data_rng: ChaCha8Rng,
    /// The world's realised noise, one value per noise dimension and step.
    world_rng: ChaCha8Rng,
}

impl EpisodeSamples {
    pub(super) fn new(scn: &Scenario, filter: &SafetyFilter, seed: u64) -> Self {
        let n = scn.filter.n_samples;
        let dims: Vec<usize> = filter.barriers().iter().map(|b| b.noise_dim()).collect();
        Self {
            sets: dims.iter().map(|d| vec![0.0; n * d]).collect(),
            window: dims
                .iter()
                .map(|d| VecDeque::with_capacity(n * d))
                .collect(),
            caps: dims.iter().map(|d| n * d).collect(),
            current: dims.iter().map(|d| vec![0.0; *d]).collect(),
            dims,
            nominal: scn.controller_noise.clone(),
            data_rng: ChaCha8Rng::seed_from_u64(seed ^ 0xda7a_5eed),
            world_rng: ChaCha8Rng::seed_from_u64(seed ^ 0x3041_d0e5),
        }
    }

    /// The sample sets for this step.
    pub(super) fn samples(&mut self, source: SampleSource, world: &Noise) -> &[Vec<f64>] {
        for (j, set) in self.sets.iter_mut().enumerate() {
            match source {
                SampleSource::World => world.fill(&mut self.data_rng, set),
                SampleSource::Window | SampleSource::Nominal => {
                    // Observed values first; the rest (warm-up) from the nominal model.
                    let seen = self.window[j].len().min(set.len());
                    for (dst, src) in set.iter_mut().zip(self.window[j].iter()) {
                        *dst = *src;
                    }
                    self.nominal.fill(&mut self.data_rng, &mut set[seen..]);
                }
            }
        }
        &self.sets
    }

    /// The world realises this step's noise `w_t` (one value per noise dimension
    /// and obstacle) from its law.
    pub(super) fn realise(&mut self, world: &Noise) {
        for (j, cur) in self.current.iter_mut().enumerate() {
            cur.clear();
            for _ in 0..self.dims[j] {
                cur.push(world.sample(&mut self.world_rng));
            }
        }
    }

    /// The world realises this step's noise from the laws an adversary played, one
    /// per obstacle (scalar noise).
    pub(super) fn realise_from(&mut self, laws: &[DiscreteLaw]) {
        for (cur, law) in self.current.iter_mut().zip(laws) {
            cur.clear();
            cur.push(law.sample(&mut self.world_rng));
        }
    }

    /// The robot observes this step's realised noise; the window keeps the last N.
    pub(super) fn observe(&mut self) {
        for (j, win) in self.window.iter_mut().enumerate() {
            let cap = self.caps[j];
            for &w in &self.current[j] {
                if win.len() >= cap {
                    win.pop_front();
                }
                win.push_back(w);
            }
        }
    }
}

/// The episode's per-obstacle sample sets handed to the filter as a [`Sampler`],
/// so that the step can write into the episode's buffers (`step_with_sampler_into`
/// takes the same copy-check-clamp path as `step_with_samples`).
pub(super) struct SetSampler<'a>(pub(super) &'a [Vec<f64>]);

impl Sampler for SetSampler<'_> {
    fn fill(&mut self, obstacle: usize, dim: usize, out: &mut [f64]) -> Result<(), SamplerError> {
        match self.0.get(obstacle) {
            Some(set) if set.len() == out.len() => {
                out.copy_from_slice(set);
                Ok(())
            }
            // The feed sizes every set N × noise_dim; a mismatch is a bug upstream.
            Some(set) => Err(SamplerError::Dimension {
                got: set.len(),
                dim,
            }),
            None => Err(SamplerError::Empty),
        }
    }
}
