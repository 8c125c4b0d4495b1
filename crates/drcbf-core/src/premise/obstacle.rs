//! The premise of the guarantee judged at one obstacle-step: the world's violation
//! probability, the W1 distance (or its planar bounds) from the world's law to the
//! controller's samples, the mass outside the support, the theorem and support
//! bound checks and the CVaR check. The episode's metrics only count the verdicts.

use crate::barrier::{Barrier, NoiseEntry};
use crate::noise::{DiscreteLaw, Noise};

use super::{mass_outside, violation_probability, w1_bounds_iid2, PremiseStep, W1ToSamples};

/// Rounding allowed in the probability checks (theorem and support bound), one
/// for both: `P_true` is a survival function evaluated in floating point, and
/// where the premise holds `R ≤ 0` gives `P_true < 1 − α` strictly (the adversarial
/// laws come close but never reach it), so an excess beyond rounding is a defect.
pub const P_TOLERANCE: f64 = 1e-9;

/// Rounding allowed in the CVaR check, relative to `1 + |R|`: R and the world's
/// CVaR are sums of a few terms of that size.
pub const CVAR_TOLERANCE: f64 = 1e-9;

/// The ambiguity set and level an episode's premise is judged against.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PremiseSet {
    /// The filter's level α: the theorem promises `P_true ≤ 1 − α`.
    pub alpha: f64,
    /// The W1 radius ε (0 for measures without a ball).
    pub epsilon: f64,
    /// The declared support `[lo, hi]`, if any.
    pub support: Option<(f64, f64)>,
    /// Whether the measure is the Wasserstein ball, whose `R` bounds the world's
    /// CVaR where the premise holds (the CVaR check, and the planar W1 bounds).
    pub ball: bool,
}

/// One obstacle at one control step, as the premise is judged on it.
pub struct ObstacleStep<'a> {
    /// The obstacle's barrier (the filter's).
    pub barrier: &'a dyn Barrier,
    /// The true state at the start of the step.
    pub state: &'a [f64],
    /// The state the controller read, where its `R` was evaluated.
    pub observed: &'a [f64],
    /// The world's noise law at this step.
    pub world: &'a Noise,
    /// The law an adversary played instead of `world` this step, if any.
    pub played: Option<&'a DiscreteLaw>,
    /// The controller's samples of this obstacle's noise this step.
    pub samples: &'a [f64],
    /// The filter's risk `R` of this obstacle this step.
    pub risk: f64,
}

/// What [`PremiseJudge::judge`] found at one obstacle-step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObstacleVerdict {
    /// The premise and its checks.
    pub premise: PremiseStep,
    /// `P_true(h(x, w) > 0)` at the true state.
    pub p_true: f64,
    /// The same at the state the controller read (equal to `p_true` without state
    /// noise): the theorem's statement is about this one.
    pub p_seen: f64,
    /// The signed clearance at the true state \[m\].
    pub clearance: f64,
    /// `p_true > 1 − α` beyond rounding.
    pub exceeds: bool,
    /// Whether W1 was bounded rather than computed (planar noise under the ball).
    pub planar: bool,
    /// `R − CVaR_world` where the CVaR check ran (the premise held and the world's
    /// CVaR is finite), else `None`.
    pub cvar_slack: Option<f64>,
}

/// Judges the premise obstacle-step by obstacle-step, keeping the world-law
/// constants (mass outside the support, CVaR) and the W1 calculator's grid from
/// step to step: they change only when the law does (at a shift).
pub struct PremiseJudge {
    set: PremiseSet,
    w1calc: W1ToSamples,
    /// Sorted samples for an adversary's W1.
    scratch: Vec<f64>,
    /// `(law, P(w ∉ [lo, hi]), P(w > hi))`.
    outside_cache: Option<(Noise, f64, f64)>,
    /// The world's `CVaR_α` of the noise.
    cvar_cache: Option<(Noise, f64)>,
}

impl PremiseJudge {
    /// A judge against `set`, for steps of up to `n_samples` samples an obstacle.
    pub fn new(set: PremiseSet, n_samples: usize) -> Self {
        Self {
            set,
            w1calc: W1ToSamples::new(),
            scratch: Vec::with_capacity(n_samples),
            outside_cache: None,
            cvar_cache: None,
        }
    }

    /// The ambiguity set judged against.
    pub fn set(&self) -> &PremiseSet {
        &self.set
    }

    /// The premise and its checks at one obstacle-step.
    pub fn judge(&mut self, o: &ObstacleStep<'_>) -> ObstacleVerdict {
        let PremiseSet {
            alpha,
            epsilon,
            support,
            ball,
        } = self.set;
        let (b, x, world, played) = (o.barrier, o.state, o.world, o.played);
        let p_true = match played {
            Some(law) => played_violation_probability(b, x, law),
            None => violation_probability(b, x, world, &[]),
        };
        let clearance = crate::barrier::clearance(b, x);
        let mut pr = PremiseStep {
            w1_to_samples: if let Some(law) = played {
                law.w1_to_samples(o.samples, &mut self.scratch)
            } else if b.noise_dim() == 1 {
                self.w1calc.w1(world, o.samples)
            } else {
                f64::NAN
            },
            ..PremiseStep::default()
        };
        // Planar noise (the uncertain centre, i.i.d. coordinates): W1 has no
        // closed form, so the ball's premise is decided by bounds.
        let planar = (b.noise_dim() == 2 && ball).then(|| w1_bounds_iid2(world, o.samples));
        (pr.w1_lower, pr.w1_upper) =
            planar.map_or((pr.w1_to_samples, pr.w1_to_samples), |p| (p.lower, p.upper));
        let (outside, above) = self.outside(world, played);
        pr.mass_outside_support = outside;
        pr.w1_clamped = match support {
            // The adversary's moves go up and stop at hi: its law is on the
            // support whenever the samples are.
            Some(_) if played.is_some() && outside == 0.0 => pr.w1_to_samples,
            Some(_) if played.is_some() => f64::NAN,
            Some(s) if b.noise_dim() == 1 => self.w1calc.clamped_from(pr.w1_to_samples, world, s),
            _ => pr.w1_to_samples,
        };
        let risk = o.risk;
        pr.risk_nonpositive = risk <= 0.0;
        pr.holds = pr.w1_upper <= epsilon && pr.mass_outside_support == 0.0 && pr.risk_nonpositive;
        pr.undecided = planar.is_some()
            && !pr.holds
            && (pr.w1_lower <= epsilon || pr.w1_lower.is_nan())
            && pr.mass_outside_support == 0.0
            && pr.risk_nonpositive;
        let exceeds = p_true > 1.0 - alpha + P_TOLERANCE;
        // The theorem bounds the violation probability at the state where R was
        // evaluated: the controller's estimate under state noise.
        let seen = o.observed;
        let p_seen = match played {
            _ if seen == x => p_true,
            Some(law) => played_violation_probability(b, seen, law),
            None => violation_probability(b, seen, world, &[]),
        };
        pr.theorem_violated = pr.holds && p_seen > 1.0 - alpha + P_TOLERANCE;
        pr.holds_on_support = pr.w1_clamped <= epsilon && pr.risk_nonpositive;
        // Clamping onto the support lowers only the values above hi, and h
        // rises with w (additive, or scaled by σ > 0): the slack is the
        // one-sided P(w > hi), for the noise ξ of a scaled entry too.
        pr.support_slack = above;
        pr.support_bound_violated = pr.holds_on_support
            && match b.noise_entry(seen) {
                NoiseEntry::Additive => true,
                NoiseEntry::Scaled { sigma, .. } => sigma > 0.0,
                _ => false,
            }
            && p_seen > 1.0 - alpha + above + P_TOLERANCE;
        let cvar_slack = self.cvar_check(&mut pr, o);
        ObstacleVerdict {
            premise: pr,
            p_true,
            p_seen,
            clearance,
            exceeds,
            planar: planar.is_some(),
            cvar_slack,
        }
    }

    /// `(P(w ∉ [lo, hi]), P(w > hi))` under the law in force (0 without a support).
    fn outside(&mut self, world: &Noise, played: Option<&DiscreteLaw>) -> (f64, f64) {
        match (self.set.support, played) {
            (None, _) => (0.0, 0.0),
            (Some((lo, hi)), Some(law)) => (law.mass_outside(lo, hi), law.sf(hi)),
            (Some((lo, hi)), None) => match &self.outside_cache {
                Some((law, m, a)) if law == world => (*m, *a),
                _ => {
                    let (m, a) = (mass_outside(world, lo, hi), world.sf(hi));
                    self.outside_cache = Some((world.clone(), m, a));
                    (m, a)
                }
            },
        }
    }

    /// The CVaR check: where the premise holds, the world's law is in the ball, so
    /// its CVaR of h at the state the controller read is at most the ball's worst
    /// case R. Far sharper than P_true ≤ 1 − α (CVaR ≥ VaR): an R that left out its
    /// radius term would pass the P_true check. Sets `cvar_world` and
    /// `cvar_violated`; the slack `R − CVaR` where it ran.
    fn cvar_check(&mut self, pr: &mut PremiseStep, o: &ObstacleStep<'_>) -> Option<f64> {
        let (b, seen, world, risk) = (o.barrier, o.observed, o.world, o.risk);
        let alpha = self.set.alpha;
        pr.cvar_world = f64::NAN;
        pr.cvar_violated = false;
        if !(self.set.ball && b.noise_dim() == 1) {
            return None;
        }
        let sigma = match b.noise_entry(seen) {
            NoiseEntry::Additive => 1.0,
            NoiseEntry::Scaled { sigma, .. } if sigma > 0.0 => sigma,
            _ => return None,
        };
        let cvar_w = match (&self.cvar_cache, o.played) {
            (_, Some(law)) => law.cvar_upper(alpha),
            (Some((law, c)), None) if law == world => *c,
            _ => {
                let c = world.cvar_upper(alpha);
                self.cvar_cache = Some((world.clone(), c));
                c
            }
        };
        pr.cvar_world = b.value(seen, &[0.0, 0.0]) + sigma * cvar_w;
        if !(pr.holds && pr.cvar_world.is_finite()) {
            return None;
        }
        let slack = risk - pr.cvar_world;
        pr.cvar_violated = slack < -CVAR_TOLERANCE * (1.0 + risk.abs());
        Some(slack)
    }
}

/// `P(h(x, w) > 0)` under an adversary's `law`: `P(w > −h₀/σ)` where h rises with
/// w — the threshold the adversary moves its mass across — else the indicator of
/// `h₀ > 0`.
fn played_violation_probability(b: &dyn Barrier, x: &[f64], law: &DiscreteLaw) -> f64 {
    let h0 = b.value(x, &[0.0, 0.0]);
    match b.noise_entry(x).rising_scale() {
        Some(sigma) => law.sf(-h0 / sigma),
        None => (h0 > 0.0) as u8 as f64,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::barrier::BarrierSpec;

    fn circle() -> Box<dyn Barrier> {
        BarrierSpec::Circle {
            name: "o".into(),
            centre: [1.0, 0.0],
            radius: 0.5,
        }
        .build()
        .expect("a valid circle")
    }

    #[test]
    fn verdict_agrees_with_the_premise_functions() {
        let b = circle();
        let world = Noise::Gaussian {
            mean: 0.0,
            std: 0.1,
        };
        let samples = [-0.15, -0.05, 0.0, 0.02, 0.11, 0.2];
        let x = [0.0, 0.0, 0.0];
        let set = PremiseSet {
            alpha: 0.9,
            epsilon: 0.5,
            support: None,
            ball: true,
        };
        let mut judge = PremiseJudge::new(set, samples.len());
        let step = |risk| ObstacleStep {
            barrier: b.as_ref(),
            state: &x,
            observed: &x,
            world: &world,
            played: None,
            samples: &samples,
            risk,
        };
        let v = judge.judge(&step(-0.1));
        assert_eq!(v.p_true, violation_probability(b.as_ref(), &x, &world, &[]));
        assert_eq!(v.p_seen, v.p_true);
        let w1 = super::super::w1_to_empirical(&world, &samples, &mut Vec::new());
        assert!((v.premise.w1_to_samples - w1).abs() < 1e-12);
        assert!(v.premise.holds && !v.premise.theorem_violated && !v.planar);
        // Additive noise under the ball: the CVaR check ran.
        assert!(v.cvar_slack.is_some() && v.premise.cvar_world.is_finite());
        // R > 0: the premise fails and no CVaR check runs; the caches give the same
        // numbers again.
        let u = judge.judge(&step(0.1));
        assert!(!u.premise.holds && u.cvar_slack.is_none());
        assert_eq!(u.premise.w1_to_samples, v.premise.w1_to_samples);
        assert_eq!(u.premise.cvar_world, v.premise.cvar_world);
    }
}
