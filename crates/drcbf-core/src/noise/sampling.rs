//! Drawing from a law.

use super::*;

impl Noise {
    /// Draws one sample.
    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> f64 {
        match *self {
            Noise::Gaussian { mean, std } => {
                let z: f64 = StandardNormal.sample(rng);
                mean + std * z
            }
            Noise::Laplace { mean, scale } => {
                // Inverse CDF on a symmetric uniform.
                let u: f64 = rng.random::<f64>() - 0.5;
                mean - scale * u.signum() * (1.0 - 2.0 * u.abs()).max(f64::MIN_POSITIVE).ln()
            }
            // rand_distr's Student-t (a normal over the root of a scaled χ²);
            // `validate` keeps dof > 1, so construction cannot fail on a checked law.
            Noise::StudentT { mean, scale, dof } => rand_distr::StudentT::new(dof)
                .map(|d| mean + scale * d.sample(rng))
                .unwrap_or(mean),
            Noise::Uniform { lo, hi } => lo + (hi - lo) * rng.random::<f64>(),
            Noise::Mixture {
                mean1,
                std1,
                mean2,
                std2,
                weight,
            } => {
                let second = rng.random::<f64>() < weight;
                let (m, s) = if second { (mean2, std2) } else { (mean1, std1) };
                Normal::new(m, s).map(|d| d.sample(rng)).unwrap_or(m)
            }
            // A base draw pushed through the map (exact: the base is continuous,
            // so the map's boundary points carry no mass). The same seed gives the
            // base's draw moved, so nominal and adversarial worlds are coupled.
            Noise::CvarWorst { ref base, .. } | Noise::ChanceWorst { ref base, .. } => {
                let w = base.sample(rng);
                self.solved_map().map_or(w, |m| m.apply(w))
            }
        }
    }

    /// Fills `out` with independent samples.
    pub fn fill<R: Rng + ?Sized>(&self, rng: &mut R, out: &mut [f64]) {
        if let (Some(map), Noise::CvarWorst { base, .. } | Noise::ChanceWorst { base, .. }) =
            (self.solved_map(), self)
        {
            for v in out.iter_mut() {
                *v = map.apply(base.sample(rng));
            }
            return;
        }
        // The law's match is hoisted out of the loop for the common laws (the
        // filter fills up to 10⁴ values a step); the draws are `sample`'s, in order.
        match *self {
            Noise::Gaussian { mean, std } => {
                for v in out.iter_mut() {
                    let z: f64 = StandardNormal.sample(rng);
                    *v = mean + std * z;
                }
            }
            Noise::Uniform { lo, hi } => {
                for v in out.iter_mut() {
                    *v = lo + (hi - lo) * rng.random::<f64>();
                }
            }
            _ => {
                for v in out.iter_mut() {
                    *v = self.sample(rng);
                }
            }
        }
    }
}
