//! Adversaries that answer the controller's own samples: at every step the world
//! draws from the worst law inside the type-1 Wasserstein ball of radius `r` around
//! the empirical law `P̂_N` of the samples the controller used at that step.
//!
//! The DR-CBF's `R(x)` is the supremum of `CVaR_α(h(x, w))` over the ball of radius
//! ε around `P̂_N`, so at `r = ε` the CVaR adversary's law attains it: for
//! `h = h₀ + σw` (σ > 0, no support cap) its CVaR is `CVaR_{P̂_N}(h) + σε/(1 − α) = R`.
//! A world that attains the bound makes the CVaR check (`CVaR_world ≤ R` where the
//! premise holds) tight: an `R` understated by any amount fails it.
//!
//! Both laws are discrete ([`DiscreteLaw`]) and move at most `r` of transport
//! (mass × distance) away from the samples, checked with the exact 1-D
//! [`DiscreteLaw::w1_to_samples`] the metrics use for the premise.

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::error::ParamError;

/// An adversary built from the controller's samples at every step (see the
/// module's docs). `world.adversary` of a scenario; the batch shifts of the same
/// names.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum SampleAdversary {
    /// The CVaR-worst law at the filter's α in the ball of radius `radius` around
    /// the samples: the upper `1 − α` tail of the samples (the atom on its edge
    /// split) moved up by `radius / (1 − α)`, never above a declared support's
    /// upper end. Without a cap (or when it does not bind) its `CVaR_α(h)` is the
    /// ball's supremum.
    #[serde(alias = "sample-cvar-worst")]
    SampleWorst {
        /// W1 radius `r ≥ 0` around the samples (spent exactly without a cap).
        radius: f64,
    },
    /// The chance-worst law in the ball: the samples just below the threshold
    /// `h(x, w) = 0` at the state the controller read moved just above it,
    /// nearest first, until `radius` is spent — the largest `P(h > 0)` in the ball.
    SampleChanceWorst {
        /// W1 radius `r ≥ 0` around the samples.
        radius: f64,
    },
}

impl SampleAdversary {
    /// The ball's radius.
    pub fn radius(&self) -> f64 {
        match *self {
            SampleAdversary::SampleWorst { radius }
            | SampleAdversary::SampleChanceWorst { radius } => radius,
        }
    }

    /// The kind as files spell it.
    pub fn kind_name(&self) -> &'static str {
        match self {
            SampleAdversary::SampleWorst { .. } => "sample-worst",
            SampleAdversary::SampleChanceWorst { .. } => "sample-chance-worst",
        }
    }

    /// `radius` finite and ≥ 0.
    pub fn validate(&self) -> Result<(), ParamError> {
        let r = self.radius();
        if r.is_finite() && r >= 0.0 {
            Ok(())
        } else {
            Err(ParamError {
                name: "world.adversary.radius",
                value: format!("{r}"),
                reason: "must be finite and ≥ 0",
            })
        }
    }

    /// Writes into `out` this step's world law for one obstacle with scalar noise
    /// entering as `h = h₀ + σw` (σ = 1 for additive noise), from the controller's
    /// `samples` of the step, the filter's level `alpha`, and the support's upper
    /// end `hi` if one is declared (nothing is moved above it). With σ ≤ 0 (h does
    /// not rise with w) the law is the samples' own. `scratch` is reused.
    ///
    /// The law's W1 to the samples (by [`DiscreteLaw::w1_to_samples`]) is at most
    /// the radius: where rounding puts it above, the budget is trimmed (by at most
    /// a few parts in 1e8 of r, in practice a few in 1e15) and the law built again.
    pub fn law_into(
        &self,
        samples: &[f64],
        alpha: f64,
        (h0, sigma): (f64, f64),
        hi: Option<f64>,
        out: &mut DiscreteLaw,
        scratch: &mut Vec<f64>,
    ) {
        let r = self.radius();
        let mut budget = r;
        for k in 0..8 {
            out.set_empirical(samples);
            if sigma > 0.0 && budget > 0.0 {
                match self {
                    SampleAdversary::SampleWorst { .. } => out.push_tail(1.0 - alpha, budget, hi),
                    SampleAdversary::SampleChanceWorst { .. } => {
                        out.push_across((-h0 / sigma).next_up(), budget, hi)
                    }
                }
            }
            let w1 = out.w1_to_samples(samples, scratch);
            if w1 <= r || w1.is_nan() {
                return;
            }
            // The excess is rounding of the W1 sum (≈ 1e-17 per unit of span), not
            // of the budget: trim by more than it, growing ×16 a try (≤ 3e-8 r).
            budget -= (w1 - r) + r * f64::EPSILON * 16f64.powi(k);
        }
        // Never reached in practice: no move at all is in any ball.
        out.set_empirical(samples);
    }
}

/// A discrete law on the line: atoms `values` (ascending) with `weights` summing
/// to 1. Built in place (its buffers are reused from step to step).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct DiscreteLaw {
    values: Vec<f64>,
    weights: Vec<f64>,
}

impl DiscreteLaw {
    /// An empty law with room for `n` atoms (`n + 1` for a split one).
    pub fn with_capacity(n: usize) -> Self {
        Self {
            values: Vec::with_capacity(n + 1),
            weights: Vec::with_capacity(n + 1),
        }
    }

    /// The atoms, ascending, and their weights.
    pub fn atoms(&self) -> impl Iterator<Item = (f64, f64)> + '_ {
        self.values
            .iter()
            .copied()
            .zip(self.weights.iter().copied())
    }

    /// Number of atoms.
    pub fn len(&self) -> usize {
        self.values.len()
    }

    /// No atoms.
    pub fn is_empty(&self) -> bool {
        self.values.is_empty()
    }

    /// The empirical law of `samples`: each `1/N`, sorted.
    pub fn set_empirical(&mut self, samples: &[f64]) {
        self.values.clear();
        self.values.extend_from_slice(samples);
        self.values.sort_by(f64::total_cmp);
        self.weights.clear();
        let n = samples.len().max(1) as f64;
        self.weights.resize(samples.len(), 1.0 / n);
    }

    /// `P(W > t)`.
    pub fn sf(&self, t: f64) -> f64 {
        // A fold from +0.0: `sum()` of no terms is −0.0.
        self.atoms()
            .filter(|&(v, _)| v > t)
            .fold(0.0, |acc, (_, p)| acc + p)
    }

    /// `P(W ∉ [lo, hi])`.
    pub fn mass_outside(&self, lo: f64, hi: f64) -> f64 {
        self.atoms()
            .filter(|&(v, _)| v < lo || v > hi)
            .fold(0.0, |acc, (_, p)| acc + p)
    }

    /// Upper `CVaR_α(W)`: the mean of the upper `1 − α` of the mass (the atom on
    /// its edge counted in part), `min_t t + E[(W − t)₊]/(1 − α)`.
    pub fn cvar_upper(&self, alpha: f64) -> f64 {
        let tail = 1.0 - alpha;
        let (mut left, mut acc) = (tail, 0.0);
        for (&v, &p) in self.values.iter().rev().zip(self.weights.iter().rev()) {
            let take = p.min(left);
            acc += take * v;
            left -= take;
            if left <= 0.0 {
                break;
            }
        }
        acc / tail
    }

    /// `(E[W], sd(W))`, two-pass.
    pub fn mean_and_std(&self) -> (f64, f64) {
        let mean = self.atoms().fold(0.0, |acc, (v, p)| acc + p * v);
        let var = self
            .atoms()
            .fold(0.0, |acc, (v, p)| acc + p * (v - mean) * (v - mean));
        (mean, var.max(0.0).sqrt())
    }

    /// A draw: atom `k` with probability `weights[k]`.
    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> f64 {
        let u: f64 = rng.random();
        let mut acc = 0.0;
        for (v, p) in self.atoms() {
            acc += p;
            if u < acc {
                return v;
            }
        }
        self.values.last().copied().unwrap_or(f64::NAN)
    }

    /// Exact `W1` to the empirical law of `samples` (uniform weights):
    /// `∫ |F − F̂_N|` over the merged breakpoints of the two step CDFs.
    /// `scratch` holds the sorted samples. NaN for no samples or no atoms.
    pub fn w1_to_samples(&self, samples: &[f64], scratch: &mut Vec<f64>) -> f64 {
        if samples.is_empty() || self.is_empty() || samples.iter().any(|s| !s.is_finite()) {
            return f64::NAN;
        }
        scratch.clear();
        scratch.extend_from_slice(samples);
        scratch.sort_by(f64::total_cmp);
        let n = scratch.len() as f64;
        let (mut i, mut j) = (0, 0);
        let (mut f, mut g) = (0.0f64, 0.0f64);
        let mut prev = self.values[0].min(scratch[0]);
        let mut w1 = 0.0f64;
        while i < self.values.len() || j < scratch.len() {
            let a = self.values.get(i).copied().unwrap_or(f64::INFINITY);
            let b = scratch.get(j).copied().unwrap_or(f64::INFINITY);
            let t = a.min(b);
            w1 += (f - g).abs() * (t - prev);
            prev = t;
            while i < self.values.len() && self.values[i] == t {
                f += self.weights[i];
                i += 1;
            }
            while j < scratch.len() && scratch[j] == t {
                j += 1;
                g = j as f64 / n;
            }
        }
        w1
    }

    /// Moves the upper `tail` of the mass up by `budget / tail`, capped at `hi`
    /// (atoms above `hi` stay); the atom on the tail's edge is split.
    fn push_tail(&mut self, tail: f64, budget: f64, hi: Option<f64>) {
        let delta = budget / tail;
        let cap = hi.unwrap_or(f64::INFINITY);
        let mut left = tail;
        let mut start = self.values.len();
        while start > 0 && left > 0.0 {
            let k = start - 1;
            let p = self.weights[k];
            if p > left {
                // Split: `p − left` stays at index k, `left` moves from k + 1.
                self.weights[k] = p - left;
                self.values.insert(k + 1, self.values[k]);
                self.weights.insert(k + 1, left);
                break;
            }
            left -= p;
            start = k;
        }
        for v in &mut self.values[start..] {
            if *v <= cap {
                *v = (*v + delta).min(cap);
            }
        }
        self.sort();
    }

    /// Moves the atoms below `to` (nearest first) up to `to` until `budget` of
    /// transport is spent, the last one in part; nothing moves above `hi`.
    fn push_across(&mut self, to: f64, budget: f64, hi: Option<f64>) {
        if hi.is_some_and(|h| to > h) {
            return;
        }
        let mut left = budget;
        let mut k = self.values.partition_point(|&v| v < to);
        while k > 0 && left > 0.0 {
            k -= 1;
            let (v, p) = (self.values[k], self.weights[k]);
            let cost = p * (to - v);
            if cost <= left {
                self.values[k] = to;
                left -= cost;
            } else {
                let moved = left / (to - v);
                self.weights[k] = p - moved;
                self.values.push(to);
                self.weights.push(moved);
                left = 0.0;
            }
        }
        self.sort();
    }

    /// Restores ascending order in place (a move leaves few atoms out of it).
    fn sort(&mut self) {
        for i in 1..self.values.len() {
            let (v, p) = (self.values[i], self.weights[i]);
            let mut k = i;
            while k > 0 && self.values[k - 1] > v {
                self.values[k] = self.values[k - 1];
                self.weights[k] = self.weights[k - 1];
                k -= 1;
            }
            self.values[k] = v;
            self.weights[k] = p;
        }
    }
}

#[cfg(test)]
mod tests;
