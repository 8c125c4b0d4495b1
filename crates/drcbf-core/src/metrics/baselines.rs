//! Each baseline's own premise and promise, checked per obstacle and step
//! against the world's exact law (see [`crate::risk::baselines`] for the
//! measures): the field's risk-aware filters judged like the DR-CBF's premise in
//! [`crate::premise`].
//!
//! With `c = h₀(x) + σ(x) w` (additive or scaled scalar noise) at the state the
//! controller read, and the world's law of `w`:
//!
//! * **gaussian** promises `P(c > 0) ≤ 1 − α` when `c` is Gaussian and the
//!   moments are the law's. Premise: the world's law is Gaussian. The *exact
//!   row* evaluates the form with the world's moments, `ρ* = μ_c + Φ⁻¹(α) σ_c`:
//!   where the premise holds and `ρ* ≤ 0`, `P_true > 1 − α` is a defect.
//! * **moment** (Cantelli) promises the same for *every* law with that mean and
//!   variance. Premise: the variance is finite. Same exact row with
//!   `sqrt(α/(1−α))`. Steps where the filter's sample `R ≤ 0` but `ρ* > 0` are
//!   where the sample moments were optimistic: what they cost.
//! * **conformal** promises, over the draw of the samples, that a new draw
//!   exceeds the selected sample with probability `1 − k/(N+1) ≤ 1 − α`
//!   (marginally). Premise: the step's samples are i.i.d. draws of the world's
//!   law. Per step the exact miss probability `P_world(c > R)` is summed; its
//!   conditional mean given the past is at most the promise, so the sum stays
//!   below `n·promise + sqrt(n ln(1/β)/2)` with probability `1 − β` (Azuma–
//!   Hoeffding; β = [`COVERAGE_BETA`]).
//! * **sample-var** promises, over the draw, `R ≥ VaR_α(c)` with probability
//!   `1 − P(Bin(N, α) ≥ k) ≥ 1 − δ`. Premise: i.i.d. samples as above. A *miss*
//!   is a step with `R < VaR_α` (exact world quantile); misses over independent
//!   draws are Binomial(n, p) at most, and more than its `1 − β` quantile fails
//!   the check. Where the premise holds, no miss and `R ≤ 0`, `P_true ≤ 1 − α`
//!   follows (`VaR ≤ R ≤ 0`): an excess is a defect.
//!
//! Noise of another form (the uncertain centre's `w ∈ ℝ²`, general barriers)
//! leaves the premise **undecided**: counted apart, never as held.

use serde::{Deserialize, Serialize};

use crate::filter::{SampleRefresh, SampleSource};
use crate::noise::Noise;
use crate::risk::{baselines, Measure};

/// β of the coverage checks: the count (or the summed miss probability) may
/// exceed its limit by chance with probability at most 1e-3.
pub const COVERAGE_BETA: f64 = 1e-3;

/// The state of a premise at one obstacle-step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum PremiseState {
    /// The premise holds.
    Held,
    /// It does not.
    Failed,
    /// It cannot be decided here (noise of a form without an exact check).
    Undecided,
}

/// What the episode fixes for a baseline's check.
#[derive(Debug, Clone)]
pub struct BaselineSetup {
    /// The measure (a baseline).
    pub measure: Measure,
    /// α.
    pub alpha: f64,
    /// N.
    pub n_samples: usize,
    /// Where the samples come from.
    pub source: SampleSource,
    /// Fresh samples each step or one set.
    pub refresh: SampleRefresh,
    /// The controller's nominal law (what `nominal` samples are drawn from).
    pub controller: Noise,
    /// The order statistics' per-step promised miss probability (conformal:
    /// `1 − k/(N+1)`; sample-var: `P(Bin(N, α) ≥ k)`), NaN for the moment forms.
    pub promised_miss: f64,
}

impl BaselineSetup {
    /// The check of a baseline `measure`; `None` for the other measures.
    pub fn new(
        measure: Measure,
        n_samples: usize,
        source: SampleSource,
        refresh: SampleRefresh,
        controller: Noise,
    ) -> Option<Self> {
        let (alpha, promised_miss) = match measure {
            Measure::Gaussian { alpha } | Measure::Moment { alpha } => (alpha, f64::NAN),
            Measure::Conformal { alpha } => (
                alpha,
                baselines::conformal_rank(n_samples, alpha)
                    .map_or(f64::NAN, |k| 1.0 - k as f64 / (n_samples as f64 + 1.0)),
            ),
            Measure::SampleVar { alpha, delta } => (
                alpha,
                baselines::sample_var_rank(n_samples, alpha, delta).map_or(f64::NAN, |k| {
                    1.0 - baselines::binomial_cdf(k - 1, n_samples, alpha)
                }),
            ),
            _ => return None,
        };
        Some(Self {
            measure,
            alpha,
            n_samples,
            source,
            refresh,
            controller,
            promised_miss,
        })
    }

    /// The measure's name as files spell it.
    pub fn name(&self) -> &'static str {
        match self.measure {
            Measure::Gaussian { .. } => "gaussian",
            Measure::Moment { .. } => "moment",
            Measure::Conformal { .. } => "conformal",
            _ => "sample-var",
        }
    }

    /// Whether the step's samples are i.i.d. draws of `world`: fresh each step,
    /// from the world's law or from a nominal law equal to it.
    fn iid(&self, world: &Noise) -> bool {
        self.refresh == SampleRefresh::PerStep
            && match self.source {
                SampleSource::World => true,
                SampleSource::Nominal => &self.controller == world,
                SampleSource::Window => false,
            }
    }

    /// One obstacle-step: `c = h0 + sigma·w` at the state the controller read
    /// (`None` for noise of another form), the filter's `risk` there, and
    /// `p_seen = P_true` at that state.
    pub fn step(
        &self,
        world: &Noise,
        c: Option<(f64, f64)>,
        risk: f64,
        p_seen: f64,
        tolerance: f64,
    ) -> BaselineStep {
        let out = BaselineStep::default();
        let exceeds = p_seen > 1.0 - self.alpha + tolerance;
        let mut out = self.decide(world, c, risk, exceeds, out);
        out.exceed_outside = exceeds && out.state != PremiseState::Held;
        out
    }

    /// One obstacle-step against a law an adversary built from this step's
    /// samples ([`crate::noise::SampleAdversary`]): the samples are then no draws
    /// of the world's law, so the order statistics' premise (i.i.d. draws) fails,
    /// and the Gaussian form's (a Gaussian world) too; the moment bound's premise
    /// (a finite variance) holds, and its exact row is checked with the played
    /// law's own moments — Cantelli's bound holds for every law with them.
    pub fn step_played(
        &self,
        played: &crate::noise::DiscreteLaw,
        c: Option<(f64, f64)>,
        risk: f64,
        p_seen: f64,
        tolerance: f64,
    ) -> BaselineStep {
        let mut out = BaselineStep::default();
        let exceeds = p_seen > 1.0 - self.alpha + tolerance;
        match (self.measure, c.filter(|&(_, s)| s >= 0.0)) {
            (_, None) => out.state = PremiseState::Undecided,
            (Measure::Moment { alpha }, Some((h0, sigma))) => {
                let (mean, sd) = played.mean_and_std();
                out.exact_risk = h0 + sigma * (mean + baselines::cantelli_score(alpha) * sd);
                out.state = PremiseState::Held;
                out.exact_row = out.exact_risk <= 0.0;
                out.exact_row_violated = out.exact_row && exceeds;
                out.optimistic = risk <= 0.0 && out.exact_risk > 0.0;
                out.certified = risk <= 0.0;
                out.certified_exceed = out.certified && exceeds;
            }
            _ => out.state = PremiseState::Failed,
        }
        out.exceed_outside = exceeds && out.state != PremiseState::Held;
        out
    }

    fn decide(
        &self,
        world: &Noise,
        c: Option<(f64, f64)>,
        risk: f64,
        exceeds: bool,
        mut out: BaselineStep,
    ) -> BaselineStep {
        let Some((h0, sigma)) = c.filter(|&(_, s)| s >= 0.0) else {
            out.state = PremiseState::Undecided;
            return out;
        };
        let score = match self.measure {
            Measure::Gaussian { alpha } => Some(baselines::gaussian_score(alpha)),
            Measure::Moment { alpha } => Some(baselines::cantelli_score(alpha)),
            _ => None,
        };
        if let Some(z) = score {
            let (mean, sd) = (world.mean().unwrap_or(f64::NAN), world.std_dev());
            let law_ok = match self.measure {
                Measure::Gaussian { .. } => matches!(world, Noise::Gaussian { .. }),
                _ => mean.is_finite() && sd.is_finite(),
            };
            out.exact_risk = h0 + sigma * (mean + z * sd);
            out.state = if law_ok {
                PremiseState::Held
            } else {
                PremiseState::Failed
            };
            out.exact_row = law_ok && out.exact_risk <= 0.0;
            out.exact_row_violated = out.exact_row && exceeds;
            out.optimistic = law_ok && risk <= 0.0 && out.exact_risk > 0.0;
            out.certified = law_ok && risk <= 0.0;
            out.certified_exceed = out.certified && exceeds;
            return out;
        }
        out.state = if self.iid(world) {
            PremiseState::Held
        } else {
            PremiseState::Failed
        };
        if out.state != PremiseState::Held || sigma <= 0.0 {
            if sigma == 0.0 && out.state == PremiseState::Held {
                // No noise at all: every sample is h0, nothing to cover.
                out.state = PremiseState::Undecided;
            }
            return out;
        }
        out.certified = risk <= 0.0;
        out.certified_exceed = out.certified && exceeds;
        match self.measure {
            Measure::Conformal { .. } => {
                out.miss = world.sf((risk - h0) / sigma);
            }
            _ => {
                let var_world = h0 + sigma * world.quantile(self.alpha);
                out.exact_risk = var_world;
                let missed = risk < var_world;
                out.miss = f64::from(u8::from(missed));
                out.theorem_violated = !missed && out.certified_exceed;
            }
        }
        out.promised_miss = self.promised_miss;
        out
    }
}

/// One obstacle-step of a baseline's check ([`BaselineSetup::step`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct BaselineStep {
    /// Held, failed or undecided.
    pub state: PremiseState,
    /// Premise held and the filter's `R ≤ 0`.
    pub certified: bool,
    /// Certified and `P_true > 1 − α` at the state the controller read.
    pub certified_exceed: bool,
    /// Moment forms: ρ with the world's exact moments; sample-var: the world's
    /// exact `VaR_α(c)`; NaN otherwise.
    pub exact_risk: f64,
    /// Moment forms: premise held and `ρ* ≤ 0` (a row of the exact check).
    pub exact_row: bool,
    /// An exact row with `P_true > 1 − α`: a defect.
    pub exact_row_violated: bool,
    /// Moment forms: the samples' `R ≤ 0` while `ρ* > 0`.
    pub optimistic: bool,
    /// Order statistics with the premise held: the miss (conformal: the exact
    /// probability `P_world(c > R)`; sample-var: 1 when `R < VaR_α`, else 0).
    pub miss: f64,
    /// Its promised value (NaN where no miss is counted).
    pub promised_miss: f64,
    /// Sample-var: premise held, no miss, `R ≤ 0` and `P_true > 1 − α`: a defect.
    pub theorem_violated: bool,
    /// The premise failed or was undecided and `P_true > 1 − α`.
    pub exceed_outside: bool,
}

impl Default for BaselineStep {
    fn default() -> Self {
        Self {
            state: PremiseState::Undecided,
            certified: false,
            certified_exceed: false,
            exact_risk: f64::NAN,
            exact_row: false,
            exact_row_violated: false,
            optimistic: false,
            miss: 0.0,
            promised_miss: f64::NAN,
            theorem_violated: false,
            exceed_outside: false,
        }
    }
}

/// A baseline's check over an episode (or, summed, over a batch cell).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct BaselineCheck {
    /// The measure (`gaussian`, `moment`, `conformal`, `sample-var`).
    pub measure: String,
    /// Obstacle-steps with the premise held.
    pub held: usize,
    /// … failed.
    pub failed: usize,
    /// … undecided (noise without an exact check).
    pub undecided: usize,
    /// Premise held and the filter's R ≤ 0.
    pub certified: usize,
    /// Of those, P_true > 1 − α.
    pub certified_exceed: usize,
    /// Moment forms: rows of the exact-moment check (premise held, ρ* ≤ 0).
    pub exact_rows: usize,
    /// Of those, P_true > 1 − α (must be 0).
    pub exact_row_violations: usize,
    /// Moment forms: steps with the samples' R ≤ 0 but ρ* > 0.
    pub optimistic_steps: usize,
    /// Order statistics: steps whose miss is counted (premise held).
    pub coverage_steps: usize,
    /// The misses: sample-var a count, conformal a sum of probabilities.
    pub misses: f64,
    /// Their promised total (Σ of the per-step promise).
    pub promised_misses: f64,
    /// Sample-var: theorem violations (premise held, no miss, R ≤ 0, P_true >
    /// 1 − α; must be 0).
    pub theorem_violations: usize,
    /// Steps with the premise failed or undecided and P_true > 1 − α.
    #[serde(default)]
    pub exceed_outside: usize,
}

impl BaselineCheck {
    /// An empty check of `measure`.
    pub fn new(measure: &str) -> Self {
        Self {
            measure: measure.to_owned(),
            ..Self::default()
        }
    }

    /// Adds one obstacle-step.
    pub fn add(&mut self, s: &BaselineStep) {
        match s.state {
            PremiseState::Held => self.held += 1,
            PremiseState::Failed => self.failed += 1,
            PremiseState::Undecided => self.undecided += 1,
        }
        self.certified += usize::from(s.certified);
        self.certified_exceed += usize::from(s.certified_exceed);
        self.exact_rows += usize::from(s.exact_row);
        self.exact_row_violations += usize::from(s.exact_row_violated);
        self.optimistic_steps += usize::from(s.optimistic);
        if s.promised_miss.is_finite() {
            self.coverage_steps += 1;
            self.misses += s.miss;
            self.promised_misses += s.promised_miss;
        }
        self.theorem_violations += usize::from(s.theorem_violated);
        self.exceed_outside += usize::from(s.exceed_outside);
    }

    /// Adds another check of the same measure (a cell of a batch).
    pub fn merge(&mut self, o: &BaselineCheck) {
        self.held += o.held;
        self.failed += o.failed;
        self.undecided += o.undecided;
        self.certified += o.certified;
        self.certified_exceed += o.certified_exceed;
        self.exact_rows += o.exact_rows;
        self.exact_row_violations += o.exact_row_violations;
        self.optimistic_steps += o.optimistic_steps;
        self.coverage_steps += o.coverage_steps;
        self.misses += o.misses;
        self.promised_misses += o.promised_misses;
        self.theorem_violations += o.theorem_violations;
        self.exceed_outside += o.exceed_outside;
    }

    /// The largest total of misses the promise allows at confidence
    /// `1 − COVERAGE_BETA` (NaN without counted steps): sample-var the
    /// `1 − β` quantile of `Binomial(n, p)`, p the per-step promise; conformal
    /// `n·p + sqrt(n ln(1/β)/2)` (Azuma–Hoeffding on the summed probabilities).
    pub fn miss_limit(&self) -> f64 {
        let n = self.coverage_steps;
        if n == 0 {
            return f64::NAN;
        }
        let p = (self.promised_misses / n as f64).clamp(0.0, 1.0);
        if self.measure == "sample-var" {
            // The least m with P(Bin(n, p) ≤ m) ≥ 1 − β.
            let (mut lo, mut hi) = (0usize, n);
            while lo < hi {
                let mid = lo + (hi - lo) / 2;
                if baselines::binomial_cdf(mid, n, p) >= 1.0 - COVERAGE_BETA {
                    hi = mid;
                } else {
                    lo = mid + 1;
                }
            }
            lo as f64
        } else {
            n as f64 * p + (n as f64 * (1.0 / COVERAGE_BETA).ln() / 2.0).sqrt()
        }
    }

    /// The coverage check failed: more misses than [`Self::miss_limit`].
    pub fn coverage_violated(&self) -> bool {
        self.coverage_steps > 0 && self.misses > self.miss_limit()
    }

    /// The defects the theorems rule out: exact-row and sample-var theorem
    /// violations (the coverage check is statistical and reported apart).
    pub fn defects(&self) -> usize {
        self.exact_row_violations + self.theorem_violations
    }
}

#[cfg(test)]
mod tests;
