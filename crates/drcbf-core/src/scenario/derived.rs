//! Quantities derived from a validated scenario: the risk measure, gains, start
//! state, step count, the world's noise law and the shift's W1 distance.

use super::Scenario;
use crate::barrier::BarrierSpec;
use crate::filter::Gains;
use crate::noise::Noise;
use crate::risk::Measure;

impl Scenario {
    /// The risk measure of the filter.
    pub fn measure(&self) -> Measure {
        self.filter
            .measure
            .build(
                self.filter.alpha,
                self.filter.lambda,
                self.filter.epsilon_value(),
                self.filter.delta_value(),
                self.filter.support,
            )
            .unwrap_or(Measure::Worst)
    }

    /// Gains as the filter wants them.
    pub fn gains(&self) -> Vec<Gains> {
        self.filter
            .gains
            .iter()
            .map(|[k1, k2]| Gains { k1: *k1, k2: *k2 })
            .collect()
    }

    /// The initial state of an episode: `initial_state` plus the seeded jitter.
    pub fn start_state(&self) -> Vec<f64> {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(self.seed ^ 0x1417_5747);
        self.initial_state
            .iter()
            .enumerate()
            .map(|(i, x)| match self.initial_jitter.get(i) {
                Some(&j) if j > 0.0 => x + rng.random_range(-j..=j),
                _ => *x,
            })
            .collect()
    }

    /// The world's noise law at time `t`: the controller's nominal law before
    /// `shift_start_secs`, `true_noise` from then on.
    pub fn world_noise_at(&self, t: f64) -> &Noise {
        if t < self.shift_start_secs {
            &self.controller_noise
        } else {
            &self.true_noise
        }
    }

    /// The adversary the world plays at time `t` (`world.adversary`, from
    /// `shift_start_secs` on), if any.
    pub fn adversary_at(&self, t: f64) -> Option<crate::noise::SampleAdversary> {
        self.world.adversary.filter(|_| t >= self.shift_start_secs)
    }

    /// Number of control steps.
    pub fn n_steps(&self) -> usize {
        // Validation caps the ratio at `limits.max_steps`, so the cast is exact.
        (self.duration_secs / self.control_dt_secs).round() as usize
    }

    /// W1 distance of the true noise to the controller's nominal noise, in the
    /// noise space the obstacles see.
    ///
    /// * All obstacles with scalar noise: the 1-D `W1 = ∫ |F − G| dt`
    ///   ([`Noise::w1_distance`]), exact up to quadrature.
    /// * Any uncertain-centre obstacle (`w ∈ ℝ²`, two i.i.d. components): the 2-D
    ///   distance with the Euclidean ground metric between the product laws
    ///   ([`Noise::w1_distance_iid2`]) — exactly `√2·|δ|` for a pure translation by
    ///   δ per component, otherwise the upper bound `min(√2·W2₁, 2·W1₁)` of the
    ///   comonotone per-component coupling (true value ≥ `max(W1₁, √2·|Δmean|)`).
    ///   [`Scenario::shift_w1_kind`] says which.
    ///
    /// Under a `world.adversary`, its radius: each step's law is that far (in W1)
    /// from the controller's samples of the step, not from `controller_noise`.
    ///
    /// The distance depends on the two laws only, so it is computed once per pair
    /// and thread (a batch cell's episodes share it) and remembered.
    pub fn shift_w1(&self) -> f64 {
        // An adversary's law is at its radius from the controller's samples.
        if let Some(a) = self.world.adversary {
            return a.radius();
        }
        let centre = self.has_centre_noise();
        let key = (centre, &self.controller_noise, &self.true_noise);
        if let Some(v) = SHIFT_W1.with(|c| {
            c.borrow()
                .iter()
                .find(|(k, a, b, _)| (*k, a, b) == key)
                .map(|e| e.3)
        }) {
            return v;
        }
        let v = if centre {
            self.controller_noise
                .w1_distance_iid2(&self.true_noise)
                .upper
        } else {
            self.controller_noise.w1_distance(&self.true_noise)
        };
        SHIFT_W1.with(|c| {
            let mut c = c.borrow_mut();
            if c.len() >= 16 {
                c.remove(0);
            }
            c.push((
                centre,
                self.controller_noise.clone(),
                self.true_noise.clone(),
                v,
            ));
        });
        v
    }

    /// Whether [`Scenario::shift_w1`] is the distance itself
    /// ([`crate::noise::W1Kind::Exact`]) or an upper bound
    /// ([`crate::noise::W1Kind::UpperBound`]: 2-D noise, not a translation).
    pub fn shift_w1_kind(&self) -> crate::noise::W1Kind {
        if self.has_centre_noise()
            && self
                .controller_noise
                .translation_to(&self.true_noise)
                .is_none()
        {
            crate::noise::W1Kind::UpperBound
        } else {
            crate::noise::W1Kind::Exact
        }
    }

    /// Some obstacle has an uncertain centre (2-D noise).
    fn has_centre_noise(&self) -> bool {
        self.obstacles
            .iter()
            .any(|o| matches!(o, BarrierSpec::UncertainCentre { .. }))
    }
}

thread_local! {
    /// [`Scenario::shift_w1`] of the last few (2-D?, nominal, true) law pairs.
    static SHIFT_W1: std::cell::RefCell<Vec<(bool, Noise, Noise, f64)>> =
        const { std::cell::RefCell::new(Vec::new()) };
}
