//! The controller's reading of the state under `mismatch.state_noise_std`.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// What the controller reads of the state: the truth plus independent zero-mean
/// Gaussian errors of the given standard deviations per component (the
/// `mismatch.state_noise_std` knob), seeded.
#[derive(Debug, Clone)]
pub struct StateEstimate {
    std: Vec<f64>,
    rng: ChaCha8Rng,
    buf: Vec<f64>,
}

impl StateEstimate {
    /// Errors of standard deviations `std` (empty: the exact state), stream `seed`.
    pub fn new(std: Vec<f64>, seed: u64) -> Self {
        Self {
            std,
            rng: ChaCha8Rng::seed_from_u64(seed ^ 0x57a7_e5e7),
            buf: Vec::new(),
        }
    }

    /// The estimate of the true state `x` (`x` itself without noise; no allocation).
    pub fn observe<'a>(&'a mut self, x: &'a [f64]) -> &'a [f64] {
        if self.std.is_empty() {
            return x;
        }
        use rand_distr::Distribution;
        self.buf.clear();
        for (v, &s) in x.iter().zip(&self.std) {
            let z: f64 = rand_distr::StandardNormal.sample(&mut self.rng);
            self.buf.push(v + s * z);
        }
        &self.buf
    }
}
