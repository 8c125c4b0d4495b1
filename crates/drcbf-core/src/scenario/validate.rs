//! [`Scenario::validate`]: range and consistency checks, section by section, each
//! failure naming its dotted key.

use super::{Epsilon, QpObjective, Realise, Robot, Scenario, ScenarioError};

/// The widest `initial_jitter` half-width accepted.
const MAX_JITTER: f64 = 1e6;

/// Bytes an episode keeps per control step (an estimate for the limit's message
/// and the memory check).
const BYTES_PER_STEP: u64 = 1_000;

/// Bytes the filter keeps per sample and obstacle (the draws, the barrier's values,
/// the risk layer's bounds and weights, the gradients): an estimate for the memory
/// check.
const BYTES_PER_SAMPLE: u64 = 256;

impl Scenario {
    fn invalid(&self, key: &str, value: impl std::fmt::Debug, reason: &str) -> ScenarioError {
        ScenarioError::Invalid {
            scenario: self.name.clone(),
            key: key.to_owned(),
            value: format!("{value:?}"),
            reason: reason.to_owned(),
        }
    }

    /// Checks ranges and consistency.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        // An MJCF robot's state length comes from its model: `validate_mjcf` checks
        // the form, the physics layer the length against the model.
        let n = self.robot.state_dim().unwrap_or(self.initial_state.len());
        self.validate_mjcf()?;
        self.validate_episode(n)?;
        self.validate_limits()?;
        self.validate_filter_numbers()?;
        self.validate_qp_weights()?;
        self.validate_goal_and_tracking()?;
        self.validate_gains_and_measure()?;
        self.validate_noise_and_obstacles()?;
        self.validate_objective(n)?;
        self.validate_path_following()?;
        self.validate_mismatch(n)?;
        self.validate_world()?;
        self.validate_jitter(n)?;
        self.validate_gusts()
    }

    /// `initial_state` (`n` finite entries), the duration, the shift start and the
    /// control period.
    fn validate_episode(&self, n: usize) -> Result<(), ScenarioError> {
        if self.initial_state.len() != n || self.initial_state.iter().any(|v| !v.is_finite()) {
            return Err(self.invalid(
                "initial_state",
                &self.initial_state,
                &format!("needs {n} finite entries"),
            ));
        }
        if !(self.duration_secs.is_finite() && self.duration_secs > 0.0) {
            return Err(self.invalid("duration_secs", self.duration_secs, "must be > 0"));
        }
        if !(self.shift_start_secs.is_finite() && self.shift_start_secs >= 0.0) {
            return Err(self.invalid(
                "shift_start_secs",
                self.shift_start_secs,
                "must be finite and ≥ 0",
            ));
        }
        if !(self.control_dt_secs.is_finite()
            && self.control_dt_secs > 0.0
            && self.control_dt_secs <= self.duration_secs)
        {
            return Err(self.invalid(
                "control_dt_secs",
                self.control_dt_secs,
                "must be > 0 and ≤ duration_secs",
            ));
        }
        Ok(())
    }

    /// The size caps: control steps against `limits.max_steps`, samples per step
    /// against `limits.max_samples`.
    fn validate_limits(&self) -> Result<(), ScenarioError> {
        let steps = self.duration_secs / self.control_dt_secs;
        if steps.round() > self.limits.max_steps as f64 {
            return Err(self.invalid(
                "duration_secs",
                self.duration_secs,
                &format!(
                    "{steps:.3e} control steps at control_dt_secs = {} exceed limits.max_steps = {} (about {} MB of episode records); raise limits.max_steps to allow it",
                    self.control_dt_secs,
                    self.limits.max_steps,
                    self.limits.max_steps.saturating_mul(BYTES_PER_STEP) / 1_000_000
                ),
            ));
        }
        if self.filter.n_samples as u64 > self.limits.max_samples {
            return Err(self.invalid(
                "filter.n_samples",
                self.filter.n_samples,
                &format!(
                    "exceeds limits.max_samples = {}; raise limits.max_samples to allow it",
                    self.limits.max_samples
                ),
            ));
        }
        // A raised cap is still bounded by the machine: the estimate is checked
        // against the memory available before anything is allocated.
        let step_bytes = (steps.round() as u64).saturating_mul(BYTES_PER_STEP);
        let sample_bytes = (self.filter.n_samples as u64)
            .saturating_mul(BYTES_PER_SAMPLE)
            .saturating_mul(self.obstacles.len().max(1) as u64);
        if let Err(budget) = crate::memory::check(step_bytes.saturating_add(sample_bytes)) {
            let (key, value) = if step_bytes >= sample_bytes {
                ("duration_secs", format!("{:?}", self.duration_secs))
            } else {
                ("filter.n_samples", self.filter.n_samples.to_string())
            };
            return Err(ScenarioError::Invalid {
                scenario: self.name.clone(),
                key: key.to_owned(),
                value,
                reason: format!(
                    "the episode would need about {} of memory ({steps:.3e} control steps, {} samples a step), more than the {} available",
                    crate::memory::human(step_bytes.saturating_add(sample_bytes)),
                    self.filter.n_samples,
                    crate::memory::human(budget)
                ),
            });
        }
        Ok(())
    }

    /// The filter's numbers: α, ε, λ, the support, `n_samples`, the gains' values
    /// and the slack penalty.
    fn validate_filter_numbers(&self) -> Result<(), ScenarioError> {
        let a = self.filter.alpha;
        if !(a > 0.0 && a < 1.0) {
            return Err(self.invalid("filter.alpha", a, "must be in (0, 1)"));
        }
        match self.filter.epsilon {
            Epsilon::Value(e) => {
                if !(e.is_finite() && e >= 0.0) {
                    return Err(self.invalid("filter.epsilon", e, "must be ≥ 0"));
                }
            }
            Epsilon::Confidence { confidence } => {
                if !(confidence > 0.0 && confidence < 1.0) {
                    return Err(self.invalid(
                        "filter.epsilon.confidence",
                        confidence,
                        "must be in (0, 1)",
                    ));
                }
                if self.filter.support.is_none() {
                    return Err(self.invalid(
                        "filter.epsilon",
                        // As the file spells it, `{ confidence = 0.95 }`.
                        format_args!("{}", self.filter.epsilon),
                        "a confidence needs filter.support (the DKW radius scales with its width)",
                    ));
                }
                // DKW bounds the sup-distance of one-dimensional CDFs: for the
                // uncertain centre's w ∈ ℝ² it is no bound on W1.
                if let Some(o) = self
                    .obstacles
                    .iter()
                    .find(|o| matches!(o, crate::barrier::BarrierSpec::UncertainCentre { .. }))
                {
                    return Err(self.invalid(
                        "filter.epsilon",
                        // As the file spells it, `{ confidence = 0.95 }`.
                        format_args!("{}", self.filter.epsilon),
                        &format!(
                            "a confidence gives the DKW radius of scalar noise; obstacle `{}` has an uncertain centre (w ∈ ℝ²), where it bounds nothing: give ε as a number",
                            o.name()
                        ),
                    ));
                }
            }
        }
        if !(self.filter.lambda.is_finite() && self.filter.lambda >= 0.0) {
            return Err(self.invalid("filter.lambda", self.filter.lambda, "must be ≥ 0"));
        }
        if let Some([lo, hi]) = self.filter.support {
            if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
                return Err(self.invalid("filter.support", [lo, hi], "needs lo ≤ hi, finite"));
            }
        }
        if self.filter.n_samples == 0 {
            return Err(self.invalid("filter.n_samples", 0, "must be ≥ 1"));
        }
        if let Some([k1, k2]) = self
            .filter
            .gains
            .iter()
            .find(|g| !g.iter().all(|k| k.is_finite() && *k > 0.0))
        {
            return Err(self.invalid("filter.gains", [k1, k2], "gains must be finite and > 0"));
        }
        if !(self.filter.slack_penalty.is_finite() && self.filter.slack_penalty > 0.0) {
            return Err(self.invalid(
                "filter.slack_penalty",
                self.filter.slack_penalty,
                "must be finite and > 0",
            ));
        }
        Ok(())
    }

    /// The QP's weights and CLF rate.
    fn validate_qp_weights(&self) -> Result<(), ScenarioError> {
        for (key, v) in [
            ("qp.q_delta", self.qp.q_delta),
            ("qp.clf_rate", self.qp.clf_rate),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(self.invalid(key, v, "must be finite and > 0"));
            }
        }
        if let Some(q) = self.qp.q_u.iter().find(|q| !(q.is_finite() && **q > 0.0)) {
            return Err(self.invalid("qp.q_u", q, "entries must be finite and > 0"));
        }
        // One weight per input, whether the objective reads them or not (an MJCF
        // robot's inputs are known only from its model: the filter checks them).
        let m = self.robot.input_dim();
        if self.robot != Robot::Mjcf && !self.qp.q_u.is_empty() && self.qp.q_u.len() != m {
            return Err(self.invalid(
                "qp.q_u",
                &self.qp.q_u,
                &format!(
                    "needs one weight per input: the {} has {m}",
                    self.robot.label()
                ),
            ));
        }
        Ok(())
    }

    /// The goal, the reference circle and the tracker gains, where given.
    fn validate_goal_and_tracking(&self) -> Result<(), ScenarioError> {
        if let Some(g) = &self.goal {
            if g.state.iter().any(|v| !v.is_finite()) {
                return Err(self.invalid("goal.state", &g.state, "entries must be finite"));
            }
            // Every robot's goal check reads the position (x, y) from it.
            if g.state.len() < 2 {
                return Err(self.invalid(
                    "goal.state",
                    &g.state,
                    "needs at least the position (x, y): 2 entries or more",
                ));
            }
            if !(g.tolerance_m.is_finite() && g.tolerance_m > 0.0) {
                return Err(self.invalid(
                    "goal.tolerance_m",
                    g.tolerance_m,
                    "must be finite and > 0",
                ));
            }
        }
        if let Some(r) = &self.reference {
            if !(r.radius.is_finite() && r.radius > 0.0) {
                return Err(self.invalid("reference.radius", r.radius, "must be finite and > 0"));
            }
            for (key, v) in [
                ("reference.centre", r.centre[0]),
                ("reference.centre", r.centre[1]),
                ("reference.omega", r.omega),
                ("reference.phase", r.phase),
            ] {
                if !v.is_finite() {
                    return Err(self.invalid(key, v, "must be finite"));
                }
            }
        }
        if let Some(t) = &self.tracker {
            for (key, v) in [
                ("tracker.kp", t.kp),
                ("tracker.kd", t.kd),
                ("tracker.k_theta", t.k_theta),
                ("tracker.k_omega", t.k_omega),
            ] {
                if !(v.is_finite() && v > 0.0) {
                    return Err(self.invalid(key, v, "must be finite and > 0"));
                }
            }
        }
        Ok(())
    }

    /// At least one gain pair, and a measure that builds from the filter settings.
    fn validate_gains_and_measure(&self) -> Result<(), ScenarioError> {
        if self.filter.gains.is_empty() {
            return Err(self.invalid(
                "filter.gains",
                &self.filter.gains,
                "needs at least one [κ₁, κ₂]",
            ));
        }
        self.filter
            .measure
            .build(
                self.filter.alpha,
                self.filter.lambda,
                self.filter.epsilon_value(),
                self.filter.delta_value(),
                self.filter.support,
            )
            .map_err(|e| self.invalid("filter.measure", self.filter.measure.as_str(), &e))?;
        Ok(())
    }

    /// Both noise laws and every obstacle.
    fn validate_noise_and_obstacles(&self) -> Result<(), ScenarioError> {
        self.controller_noise.validate().map_err(|e| {
            self.invalid("controller_noise", &self.controller_noise, &e.to_string())
        })?;
        self.true_noise
            .validate()
            .map_err(|e| self.invalid("true_noise", &self.true_noise, &e.to_string()))?;
        for o in &self.obstacles {
            o.build()
                .map_err(|e| self.invalid("obstacles", o.name(), &e.to_string()))?;
        }
        Ok(())
    }

    /// What the QP objective needs: a goal of `n` entries (CLF); a reference (the
    /// quadcopter) or a goal (the others) for min-norm.
    fn validate_objective(&self, n: usize) -> Result<(), ScenarioError> {
        match self.qp.objective {
            QpObjective::Clf => {
                let goal = self.goal.as_ref().ok_or_else(|| {
                    self.invalid("goal", "missing", "the clf objective needs a goal")
                })?;
                if goal.state.len() != n {
                    return Err(self.invalid(
                        "goal.state",
                        &goal.state,
                        &format!("needs {n} entries"),
                    ));
                }
            }
            QpObjective::MinNorm => {
                if self.robot == Robot::PlanarQuadcopter && self.reference.is_none() {
                    return Err(self.invalid(
                        "reference",
                        "missing",
                        "the quadcopter tracker needs a reference",
                    ));
                }
                if self.robot != Robot::PlanarQuadcopter && self.goal.is_none() {
                    return Err(self.invalid(
                        "goal",
                        "missing",
                        &format!("the {} needs a goal", self.robot.label()),
                    ));
                }
            }
        }
        Ok(())
    }

    /// The path-following settings: a reference circle and parameters in [0, 1000].
    fn validate_path_following(&self) -> Result<(), ScenarioError> {
        if let Some(pf) = &self.path_following {
            if self.reference.is_none() {
                return Err(self.invalid("path_following", "set", "needs a [reference] circle"));
            }
            for (key, v) in [
                ("path_following.max_lead_rad", pf.max_lead_rad),
                ("path_following.max_error_m", pf.max_error_m),
                ("path_following.stuck_speed_mps", pf.stuck_speed_mps),
                ("path_following.stuck_secs", pf.stuck_secs),
                ("path_following.stuck_window_secs", pf.stuck_window_secs),
                ("path_following.stuck_progress_m", pf.stuck_progress_m),
            ] {
                if !(v.is_finite() && (0.0..=1e3).contains(&v)) {
                    return Err(self.invalid(key, v, "must be in [0, 1000]"));
                }
            }
        }
        Ok(())
    }

    /// `[mjcf]`: present exactly for `robot = "mjcf"`, and what such a robot
    /// supports (a site goal, the min-norm objective, circular obstacles, no
    /// reference, realised obstacles or model-changing mismatch).
    fn validate_mjcf(&self) -> Result<(), ScenarioError> {
        let Some(m) = &self.mjcf else {
            if self.robot == Robot::Mjcf {
                return Err(self.invalid(
                    "mjcf",
                    "missing",
                    "robot = \"mjcf\" needs an [mjcf] table naming the barrier site (mjcf.site)",
                ));
            }
            return Ok(());
        };
        if self.robot != Robot::Mjcf {
            return Err(self.invalid(
                "mjcf",
                self.robot.label(),
                "an [mjcf] table needs robot = \"mjcf\"",
            ));
        }
        if m.site.is_empty() {
            return Err(self.invalid("mjcf.site", &m.site, "must name a site of the model"));
        }
        let n = self.initial_state.len();
        if n < 2 || !n.is_multiple_of(2) {
            return Err(self.invalid(
                "initial_state",
                &self.initial_state,
                "an MJCF robot's state is (qpos, qvel): an even number ≥ 2 of entries",
            ));
        }
        for (key, v) in [("mjcf.kp", m.kp), ("mjcf.kd", m.kd)] {
            if !(v.is_finite() && (0.0..=1e6).contains(&v)) {
                return Err(self.invalid(key, v, "must be in [0, 1e6]"));
            }
        }
        if let Some(r) = m.site_radius_m {
            if !(r.is_finite() && r >= 0.0) {
                return Err(self.invalid("mjcf.site_radius_m", r, "must be finite and ≥ 0"));
            }
        }
        match m.nominal {
            crate::scenario::MjcfNominal::JointPd => {
                if m.q_target.len() != n / 2 || m.q_target.iter().any(|v| !v.is_finite()) {
                    return Err(self.invalid(
                        "mjcf.q_target",
                        &m.q_target,
                        &format!("the joint-pd nominal needs {} finite joint targets", n / 2),
                    ));
                }
            }
            crate::scenario::MjcfNominal::SitePd => {}
        }
        match &self.goal {
            Some(g) if g.state.len() == 2 && g.state.iter().all(|v| v.is_finite()) => {}
            Some(g) => {
                return Err(self.invalid(
                    "goal.state",
                    &g.state,
                    "an MJCF robot's goal is a position (x, y) of its site",
                ))
            }
            None => {
                return Err(self.invalid("goal", "missing", "the MJCF robot needs a goal"));
            }
        }
        if self.qp.objective != QpObjective::MinNorm {
            return Err(self.invalid(
                "qp.objective",
                "clf",
                "an MJCF robot uses the min-norm objective (its nominal is [mjcf].nominal)",
            ));
        }
        if let Some(o) = self
            .obstacles
            .iter()
            .find(|o| !matches!(o, crate::barrier::BarrierSpec::Circle { .. }))
        {
            return Err(self.invalid(
                "obstacles",
                o.name(),
                "an MJCF robot's barriers are circles on its site (kind = \"circle\")",
            ));
        }
        if self.reference.is_some() || self.path_following.is_some() || self.tracker.is_some() {
            return Err(self.invalid(
                "reference",
                "set",
                "an MJCF robot has no reference, tracker or path following",
            ));
        }
        if self.world.realise != Realise::Off {
            return Err(self.invalid(
                "world.realise",
                "on",
                "realised obstacles are not supported for an MJCF robot",
            ));
        }
        if self.mismatch.changes_model() {
            return Err(self.invalid(
                "mismatch",
                "set",
                "an MJCF robot's model mismatch is its mjcf.controller_model (a second MJCF)",
            ));
        }
        Ok(())
    }

    /// The model mismatch, and that each of its knobs exists on the robot.
    fn validate_mismatch(&self, n: usize) -> Result<(), ScenarioError> {
        self.mismatch
            .check(n)
            .map_err(|(key, value, reason)| self.invalid(key, value, &reason))?;
        if self.mismatch.rotor_time_constant_secs > 0.0 && self.robot != Robot::PlanarQuadcopter {
            return Err(self.invalid(
                "mismatch.rotor_time_constant_secs",
                self.mismatch.rotor_time_constant_secs,
                "only the quadcopter has rotors",
            ));
        }
        if self.mismatch.wheel_friction.is_some() && self.robot != Robot::DiffDrive {
            return Err(self.invalid(
                "mismatch.wheel_friction",
                self.mismatch.wheel_friction.unwrap_or(0.0),
                "only the diff-drive has wheels",
            ));
        }
        if self.mismatch.servo_gain_scale != 1.0 && self.robot == Robot::PlanarQuadcopter {
            return Err(self.invalid(
                "mismatch.servo_gain_scale",
                self.mismatch.servo_gain_scale,
                "the quadcopter has no velocity servos (use rotor_time_constant_secs)",
            ));
        }
        Ok(())
    }

    /// How the world's noise becomes physical, for the robot.
    fn validate_world(&self) -> Result<(), ScenarioError> {
        if let Some(adv) = self.world.adversary {
            adv.validate()
                .map_err(|e| self.invalid(e.name, adv.radius(), e.reason))?;
            if let Some(b) = self
                .obstacles
                .iter()
                .find(|b| matches!(b, crate::barrier::BarrierSpec::UncertainCentre { .. }))
            {
                return Err(self.invalid(
                    "world.adversary",
                    adv.kind_name(),
                    &format!(
                        "needs scalar noise on every obstacle; `{}` has an uncertain centre (planar noise)",
                        b.name()
                    ),
                ));
            }
            if self.world.realise == Realise::PerEpisode {
                return Err(self.invalid(
                    "world.adversary",
                    adv.kind_name(),
                    "plays a new law every step, so it cannot be realised once per episode (use world.realise = \"per-step\" or \"off\")",
                ));
            }
        }
        if self.robot == Robot::DiffDrive && self.world.realise != Realise::Off {
            // The twin would be the look-ahead point's inflated disc measured from the
            // chassis: a different quantity from the one the barrier guards.
            return Err(self.invalid(
                "world.realise",
                if self.world.realise == Realise::PerStep {
                    "per-step"
                } else {
                    "per-episode"
                },
                "is not available for the diff-drive (its barrier is on the look-ahead point, not the chassis)",
            ));
        }
        Ok(())
    }

    /// `initial_jitter`: none, or `n` half-widths in `[0, MAX_JITTER]` (a wider one would
    /// overflow the uniform draw; no state is that far from its start).
    fn validate_jitter(&self, n: usize) -> Result<(), ScenarioError> {
        if !self.initial_jitter.is_empty()
            && (self.initial_jitter.len() != n
                || self
                    .initial_jitter
                    .iter()
                    .any(|v| !(v.is_finite() && (0.0..=MAX_JITTER).contains(v))))
        {
            return Err(self.invalid(
                "initial_jitter",
                &self.initial_jitter,
                &format!("needs {n} entries in [0, {MAX_JITTER:e}] (or none)"),
            ));
        }
        Ok(())
    }

    /// The gusts' times, forces and torques.
    fn validate_gusts(&self) -> Result<(), ScenarioError> {
        for g in &self.gusts {
            if !(g.start_secs.is_finite() && g.duration_secs.is_finite() && g.duration_secs >= 0.0)
                || g.force.iter().any(|f| !f.is_finite())
                || !g.torque.is_finite()
            {
                return Err(self.invalid(
                    "gusts",
                    g,
                    "needs finite start, duration ≥ 0, finite force and torque",
                ));
            }
        }
        Ok(())
    }
}
