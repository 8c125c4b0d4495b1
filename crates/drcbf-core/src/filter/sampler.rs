//! Where a filter's noise samples come from: the [`Sampler`] trait, the filter's
//! own draws from a noise model ([`ModelSampler`]) and an empirical source over
//! observed data ([`EmpiricalSampler`]).
//!
//! [`super::SafetyFilter::step_with_sampler`] asks a sampler for each obstacle's
//! `N × noise_dim` values at every step; [`super::SafetyFilter::step`] uses the
//! filter's own [`ModelSampler`].

use std::collections::VecDeque;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use thiserror::Error;

use crate::noise::Noise;

/// Errors of a sampler, naming the bad value.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum SamplerError {
    /// An empirical source with nothing observed yet.
    #[error("empirical sampler: no samples observed yet")]
    Empty,
    /// A sample of the wrong dimension.
    #[error(
        "empirical sampler: a sample of {got} values, the source holds {dim}-dimensional samples"
    )]
    Dimension {
        /// Values given.
        got: usize,
        /// The source's dimension.
        dim: usize,
    },
    /// A non-finite value.
    #[error("empirical sampler: non-finite value {value} at index {index}")]
    NonFinite {
        /// Index in the data.
        index: usize,
        /// The value.
        value: f64,
    },
    /// A window of no samples, or a dimension of 0.
    #[error("empirical sampler: `{name}` = 0, must be ≥ 1")]
    Zero {
        /// `capacity` or `dim`.
        name: &'static str,
    },
}

/// A source of noise samples for the filter.
pub trait Sampler {
    /// Fills `out` with the step's samples of obstacle `obstacle`: `out.len() / dim`
    /// samples of dimension `dim` (the barrier's noise dimension), row-major.
    fn fill(&mut self, obstacle: usize, dim: usize, out: &mut [f64]) -> Result<(), SamplerError>;
}

/// I.i.d. draws from a noise model, every component independently (what the
/// filter samples by itself, from `FilterConfig::noise`).
#[derive(Debug, Clone)]
pub struct ModelSampler {
    noise: Noise,
    rng: ChaCha8Rng,
}

impl ModelSampler {
    /// Draws from `noise` with a ChaCha8 stream seeded by `seed`.
    pub fn new(noise: Noise, seed: u64) -> Self {
        Self {
            noise,
            rng: ChaCha8Rng::seed_from_u64(seed),
        }
    }

    /// Restarts the stream from `seed`.
    pub fn reseed(&mut self, seed: u64) {
        self.rng = ChaCha8Rng::seed_from_u64(seed);
    }

    /// The stream's position: its key, stream and word position (the noise
    /// law is configuration, not state).
    pub fn rng_state(&self) -> RngState {
        RngState {
            seed: self.rng.get_seed(),
            stream: self.rng.get_stream(),
            word_pos: self.rng.get_word_pos(),
        }
    }

    /// Puts the stream at `state` (from [`ModelSampler::rng_state`]): the draws
    /// that follow are those that followed there.
    pub fn set_rng_state(&mut self, state: &RngState) {
        let mut rng = ChaCha8Rng::from_seed(state.seed);
        rng.set_stream(state.stream);
        rng.set_word_pos(state.word_pos);
        self.rng = rng;
    }
}

/// The position of a [`ModelSampler`]'s ChaCha8 stream.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RngState {
    /// The 32-byte key.
    pub seed: [u8; 32],
    /// The stream number.
    pub stream: u64,
    /// The position in the stream, in 32-bit words.
    pub word_pos: u128,
}

/// What a filter's own sampling holds between steps: the stream's position,
/// the current samples per obstacle (`N × noise_dim`, row-major) and whether an
/// episode's samples are drawn (`sampling = per-episode`: the next steps reuse
/// them).
#[derive(Debug, Clone, PartialEq)]
pub struct SamplerState {
    /// The stream's position.
    pub rng: RngState,
    /// The current samples per obstacle.
    pub samples: Vec<Vec<f64>>,
    /// Whether the current samples are drawn (per-episode sampling keeps them).
    pub drawn: bool,
}

impl Sampler for ModelSampler {
    fn fill(&mut self, _obstacle: usize, _dim: usize, out: &mut [f64]) -> Result<(), SamplerError> {
        self.noise.fill(&mut self.rng, out);
        Ok(())
    }
}

/// An empirical noise source: the last `capacity` samples observed (a sliding
/// window), or a fixed data set. Each step it hands out its samples oldest first,
/// repeated cyclically when the filter asks for more than it holds (so a window
/// that is still filling up is used as it is). The same data serve every obstacle
/// of its dimension.
#[derive(Debug, Clone)]
pub struct EmpiricalSampler {
    dim: usize,
    capacity: usize,
    data: VecDeque<f64>,
}

impl EmpiricalSampler {
    /// An empty window of `capacity` samples of dimension `dim`.
    pub fn window(dim: usize, capacity: usize) -> Result<Self, SamplerError> {
        if dim == 0 {
            return Err(SamplerError::Zero { name: "dim" });
        }
        if capacity == 0 {
            return Err(SamplerError::Zero { name: "capacity" });
        }
        Ok(Self {
            dim,
            capacity,
            data: VecDeque::with_capacity(dim * capacity),
        })
    }

    /// A fixed data set: `data` holds samples of dimension `dim`, row-major.
    pub fn from_data(dim: usize, data: &[f64]) -> Result<Self, SamplerError> {
        if dim == 0 {
            return Err(SamplerError::Zero { name: "dim" });
        }
        if !data.len().is_multiple_of(dim) {
            return Err(SamplerError::Dimension {
                got: data.len() % dim,
                dim,
            });
        }
        let mut s = Self::window(dim, (data.len() / dim).max(1))?;
        for w in data.chunks_exact(dim) {
            s.observe(w)?;
        }
        Ok(s)
    }

    /// Adds one observed sample, dropping the oldest when the window is full.
    pub fn observe(&mut self, w: &[f64]) -> Result<(), SamplerError> {
        if w.len() != self.dim {
            return Err(SamplerError::Dimension {
                got: w.len(),
                dim: self.dim,
            });
        }
        if let Some((index, &value)) = w.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(SamplerError::NonFinite { index, value });
        }
        if self.len() == self.capacity {
            self.data.drain(..self.dim);
        }
        self.data.extend(w);
        Ok(())
    }

    /// Samples held.
    pub fn len(&self) -> usize {
        self.data.len() / self.dim
    }

    /// Whether nothing was observed yet.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }
}

impl Sampler for EmpiricalSampler {
    fn fill(&mut self, _obstacle: usize, dim: usize, out: &mut [f64]) -> Result<(), SamplerError> {
        if dim != self.dim {
            return Err(SamplerError::Dimension {
                got: dim,
                dim: self.dim,
            });
        }
        if self.data.is_empty() {
            return Err(SamplerError::Empty);
        }
        let held = self.data.len();
        for (k, v) in out.iter_mut().enumerate() {
            *v = self.data[k % held];
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rng_state_round_trips() {
        let mut a = ModelSampler::new(
            Noise::Gaussian {
                mean: 0.0,
                std: 1.0,
            },
            7,
        );
        let mut buf = [0.0; 5];
        a.fill(0, 1, &mut buf).unwrap();
        let state = a.rng_state();
        let mut b = ModelSampler::new(
            Noise::Gaussian {
                mean: 0.0,
                std: 1.0,
            },
            99,
        );
        b.set_rng_state(&state);
        let (mut x, mut y) = ([0.0; 7], [0.0; 7]);
        a.fill(0, 1, &mut x).unwrap();
        b.fill(0, 1, &mut y).unwrap();
        assert_eq!(x, y);
        assert_eq!(a.rng_state(), b.rng_state());
    }

    #[test]
    fn window_slides_and_cycles() {
        let mut e = EmpiricalSampler::window(1, 3).unwrap();
        let mut out = [0.0; 5];
        assert_eq!(e.fill(0, 1, &mut out), Err(SamplerError::Empty));
        for w in [1.0, 2.0, 3.0, 4.0] {
            e.observe(&[w]).unwrap();
        }
        assert_eq!(e.len(), 3);
        e.fill(0, 1, &mut out).unwrap();
        assert_eq!(out, [2.0, 3.0, 4.0, 2.0, 3.0]);
    }

    #[test]
    fn rejects_bad_data() {
        assert_eq!(
            EmpiricalSampler::from_data(2, &[1.0, 2.0, 3.0]).unwrap_err(),
            SamplerError::Dimension { got: 1, dim: 2 }
        );
        let mut e = EmpiricalSampler::window(2, 4).unwrap();
        assert!(matches!(
            e.observe(&[0.0, f64::NAN]),
            Err(SamplerError::NonFinite { index: 1, .. })
        ));
        let mut out = [0.0; 4];
        assert_eq!(
            e.fill(0, 1, &mut out),
            Err(SamplerError::Dimension { got: 1, dim: 2 })
        );
    }
}
