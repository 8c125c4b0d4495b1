//! The filter's differentiable parameters θ: their fixed order, names, values
//! and the checked setter ([`SafetyFilter::set_parameters`]).
//!
//! Order (`docs/derivatives.md#parameters`):
//! 1. the measure's radius: `epsilon` (Wasserstein ball) or `lambda` (Wasserstein
//!    penalty, paper case 2), if it has one;
//! 2. per obstacle `j`: `k1[name_j]`, and `k2[name_j]` at relative degree 2;
//! 3. per obstacle: its barrier's parameters, `name_j.<param>`
//!    ([`Barrier::parameter_names`](crate::barrier::Barrier::parameter_names));
//! 4. the CLF objective's `q_u[0..m]`, `q_delta`, `rate`;
//! 5. `slack_penalty`.

use super::{FilterError, Objective, SafetyFilter};
use crate::risk::Measure;

/// One entry of θ.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Slot {
    Epsilon,
    Lambda,
    K1(usize),
    K2(usize),
    /// Obstacle `j`'s barrier parameter `k`.
    Barrier(usize, usize),
    Qu(usize),
    QDelta,
    Rate,
    SlackPenalty,
}

/// Whether a parameter must be `> 0` (else `≥ 0`) for the slots checked here.
pub(super) fn domain(slot: Slot, v: f64) -> Result<(), &'static str> {
    if !v.is_finite() {
        return Err("must be finite");
    }
    match slot {
        Slot::Epsilon if v < 0.0 => Err("must be >= 0"),
        Slot::Lambda
        | Slot::K1(_)
        | Slot::K2(_)
        | Slot::Qu(_)
        | Slot::QDelta
        | Slot::Rate
        | Slot::SlackPenalty
            if v <= 0.0 =>
        {
            Err("must be > 0")
        }
        _ => Ok(()),
    }
}

impl SafetyFilter {
    /// The slots of θ in order, into `out` (cleared; no allocation once it has
    /// the capacity).
    pub(super) fn theta_slots(&self, out: &mut Vec<Slot>) {
        out.clear();
        match self.cfg.measure {
            Measure::WassersteinBall { .. } => out.push(Slot::Epsilon),
            Measure::WassersteinPenalty { .. } | Measure::PaperCase2 { .. } => {
                out.push(Slot::Lambda)
            }
            _ => {}
        }
        for j in 0..self.barriers.len() {
            out.push(Slot::K1(j));
            if self.degree == 2 {
                out.push(Slot::K2(j));
            }
        }
        for (j, b) in self.barriers.iter().enumerate() {
            out.extend((0..b.parameter_names().len()).map(|k| Slot::Barrier(j, k)));
        }
        if let Objective::Clf { q_u, .. } = &self.cfg.objective {
            out.extend((0..q_u.len()).map(Slot::Qu));
            out.push(Slot::QDelta);
            out.push(Slot::Rate);
        }
        out.push(Slot::SlackPenalty);
    }

    /// The value of one slot.
    pub(super) fn theta_get(&self, slot: Slot) -> f64 {
        match (slot, &self.cfg.measure, &self.cfg.objective) {
            (Slot::Epsilon, Measure::WassersteinBall { epsilon, .. }, _) => *epsilon,
            (Slot::Lambda, Measure::WassersteinPenalty { lambda, .. }, _)
            | (Slot::Lambda, Measure::PaperCase2 { lambda, .. }, _) => *lambda,
            (Slot::K1(j), _, _) => self.gains[j].k1,
            (Slot::K2(j), _, _) => self.gains[j].k2,
            (Slot::Barrier(j, k), _, _) => {
                let mut buf = [0.0; 16];
                let b = &self.barriers[j];
                let n = b.parameter_names().len().min(16);
                b.parameters(&mut buf[..n]);
                buf.get(k).copied().unwrap_or(f64::NAN)
            }
            (Slot::Qu(i), _, Objective::Clf { q_u, .. }) => q_u[i],
            (Slot::QDelta, _, Objective::Clf { q_delta, .. }) => *q_delta,
            (Slot::Rate, _, Objective::Clf { rate, .. }) => *rate,
            (Slot::SlackPenalty, _, _) => self.cfg.slack_penalty,
            _ => f64::NAN,
        }
    }

    /// Sets one slot without the checks of [`SafetyFilter::set_parameters`] (the
    /// sensitivity's perturbations); a barrier refusing the value is an `Err`.
    /// Touches neither QP: the sensitivity builds its own QP data.
    pub(super) fn theta_set_raw(&mut self, slot: Slot, v: f64) -> Result<(), &'static str> {
        match (slot, &mut self.cfg.measure, &mut self.cfg.objective) {
            (Slot::Epsilon, Measure::WassersteinBall { epsilon, .. }, _) => *epsilon = v,
            (Slot::Lambda, Measure::WassersteinPenalty { lambda, .. }, _)
            | (Slot::Lambda, Measure::PaperCase2 { lambda, .. }, _) => *lambda = v,
            (Slot::K1(j), _, _) => self.gains[j].k1 = v,
            (Slot::K2(j), _, _) => self.gains[j].k2 = v,
            (Slot::Barrier(j, k), _, _) => {
                let mut buf = [0.0; 16];
                let b = &mut self.barriers[j];
                let n = b.parameter_names().len();
                if k >= n || n > 16 {
                    return Err("no such barrier parameter");
                }
                b.parameters(&mut buf[..n]);
                buf[k] = v;
                b.set_parameters(&buf[..n]).map_err(|(_, r)| r)?;
            }
            (Slot::Qu(i), _, Objective::Clf { q_u, .. }) => q_u[i] = v,
            (Slot::QDelta, _, Objective::Clf { q_delta, .. }) => *q_delta = v,
            (Slot::Rate, _, Objective::Clf { rate, .. }) => *rate = v,
            (Slot::SlackPenalty, _, _) => self.cfg.slack_penalty = v,
            _ => return Err("not a parameter of this filter"),
        }
        Ok(())
    }

    /// The names of θ, in its fixed order (module docs; `docs/derivatives.md`):
    /// `epsilon` or `lambda`, `k1[obs]` (and `k2[obs]`), `obs.radius`, …,
    /// `q_u[i]`, `q_delta`, `rate`, `slack_penalty`.
    pub fn parameter_names(&self) -> Vec<String> {
        let mut slots = Vec::new();
        self.theta_slots(&mut slots);
        slots.iter().map(|&s| self.slot_name(s)).collect()
    }

    fn slot_name(&self, slot: Slot) -> String {
        let obs = |j: usize| self.barriers[j].name();
        match slot {
            Slot::Epsilon => "epsilon".into(),
            Slot::Lambda => "lambda".into(),
            Slot::K1(j) => format!("k1[{}]", obs(j)),
            Slot::K2(j) => format!("k2[{}]", obs(j)),
            Slot::Barrier(j, k) => {
                let names = self.barriers[j].parameter_names();
                format!("{}.{}", obs(j), names.get(k).copied().unwrap_or("?"))
            }
            Slot::Qu(i) => format!("q_u[{i}]"),
            Slot::QDelta => "q_delta".into(),
            Slot::Rate => "rate".into(),
            Slot::SlackPenalty => "slack_penalty".into(),
        }
    }

    /// θ, in the order of [`SafetyFilter::parameter_names`].
    pub fn parameters(&self) -> Vec<f64> {
        let mut slots = Vec::new();
        self.theta_slots(&mut slots);
        slots.iter().map(|&s| self.theta_get(s)).collect()
    }

    /// Sets θ (order of [`SafetyFilter::parameter_names`]). Checked first, all or
    /// nothing: the length, every value finite, radii, half sizes, gains and
    /// weights `> 0`, `epsilon ≥ 0`, a state bound's `min < max`; the error names
    /// the index and value. The QPs' fixed costs are rewritten; the next step
    /// uses the new values, and [`SafetyFilter::sensitivity_into`] waits for it.
    pub fn set_parameters(&mut self, theta: &[f64]) -> Result<(), FilterError> {
        let mut slots = Vec::new();
        self.theta_slots(&mut slots);
        let bad = |f: &Self, index: usize, value: f64, reason: &str| {
            let name = slots
                .get(index)
                .map_or_else(|| "θ".to_owned(), |&s| f.slot_name(s));
            FilterError::InvalidParameter {
                index,
                name,
                value,
                reason: reason.to_owned(),
            }
        };
        if theta.len() != slots.len() {
            return Err(bad(
                self,
                theta.len(),
                theta.len() as f64,
                &format!("θ needs {} entries", slots.len()),
            ));
        }
        for (k, (&s, &v)) in slots.iter().zip(theta).enumerate() {
            domain(s, v).map_err(|r| bad(self, k, v, r))?;
        }
        // Each barrier's parameters together, on a copy (all or nothing).
        let mut start = slots.len();
        for (k, s) in slots.iter().enumerate() {
            if let Slot::Barrier(j, 0) = *s {
                start = start.min(k);
                let n = self.barriers[j].parameter_names().len();
                let mut probe = self.barriers[j].parameters_vec();
                probe.copy_from_slice(&theta[k..k + n]);
                let mut trial = self.barriers[j].parameters_vec();
                self.barriers[j].parameters(&mut trial);
                if let Err((i, r)) = self.barriers[j].set_parameters(&probe) {
                    return Err(bad(self, k + i, theta[k + i], r));
                }
                // Undo until every check has passed.
                let _ = self.barriers[j].set_parameters(&trial);
            }
        }
        if let (crate::filter::FilterKind::CvarCbc, Measure::WassersteinBall { .. }) =
            (self.cfg.kind, self.cfg.measure)
        {
            let x0 = vec![0.0; self.model.state_dim()];
            let additive = self
                .barriers
                .iter()
                .all(|b| matches!(b.noise_entry(&x0), crate::barrier::NoiseEntry::Additive));
            if let Some(k) = slots.iter().position(|s| *s == Slot::Epsilon) {
                if theta[k] > 0.0 && !additive {
                    return Err(bad(
                        self,
                        k,
                        theta[k],
                        "the distributionally robust cvar-cbc needs additive noise",
                    ));
                }
            }
        }
        for (k, &s) in slots.iter().enumerate() {
            match s {
                Slot::Barrier(j, 0) => {
                    let n = self.barriers[j].parameter_names().len();
                    self.barriers[j]
                        .set_parameters(&theta[k..k + n])
                        .map_err(|(i, r)| bad(self, k + i, theta[k + i], r))?;
                }
                Slot::Barrier(..) => {}
                _ => self
                    .theta_set_raw(s, theta[k])
                    .map_err(|r| bad(self, k, theta[k], r))?,
            }
        }
        // Keep the configuration's gains in step with the filter's.
        self.cfg.gains.clone_from(&self.gains);
        self.init_costs();
        // The last step was taken with the old θ: no sensitivity until the next.
        self.last.taken = false;
        Ok(())
    }
}

/// A barrier's parameters as a vector (helper of the checked setter).
trait ParamsVec {
    fn parameters_vec(&self) -> Vec<f64>;
}

impl ParamsVec for Box<dyn crate::barrier::Barrier> {
    fn parameters_vec(&self) -> Vec<f64> {
        let mut v = vec![0.0; self.parameter_names().len()];
        self.parameters(&mut v);
        v
    }
}
