//! [`Scenario::validate`]: range and consistency checks, section by section, each
//! failure naming its dotted key.
//!
//! Each range is the [`Rule`](crate::error::Rule) its key declares in `keys.rs`
//! (one rule, one message); what a rule cannot say (lengths, other keys, kinds) is
//! checked here by hand.

use super::keys::{self as k, Key};
use super::{Epsilon, QpObjective, Realise, Robot, Scenario, ScenarioError};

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

    /// `v` against the rule `key` declares.
    fn check(&self, key: &Key, v: f64) -> Result<(), ScenarioError> {
        key.rule
            .check(v)
            .map_err(|reason| self.invalid(key.key, v, &reason))
    }

    /// Every entry of `vs` against the rule `key` declares (the error shows the
    /// first one outside it).
    fn check_each(&self, key: &Key, vs: &[f64]) -> Result<(), ScenarioError> {
        key.rule
            .check_each(vs)
            .map_err(|(v, reason)| self.invalid(key.key, v, &reason))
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
        self.validate_noise_and_obstacles(n)?;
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
        if self.initial_state.len() != n {
            return Err(self.invalid(
                k::INITIAL_STATE.key,
                &self.initial_state,
                &format!("needs {n} entries"),
            ));
        }
        self.check_each(&k::INITIAL_STATE, &self.initial_state)?;
        self.check(&k::DURATION_SECS, self.duration_secs)?;
        self.check(&k::SHIFT_START_SECS, self.shift_start_secs)?;
        self.check(&k::CONTROL_DT_SECS, self.control_dt_secs)?;
        if self.control_dt_secs > self.duration_secs {
            return Err(self.invalid(
                k::CONTROL_DT_SECS.key,
                self.control_dt_secs,
                "must be ≤ duration_secs",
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
        self.check(&k::FILTER_ALPHA, self.filter.alpha)?;
        match self.filter.epsilon {
            Epsilon::Value(e) => self.check(&k::FILTER_EPSILON, e)?,
            Epsilon::Confidence { confidence } => {
                self.check(&k::FILTER_EPSILON_CONFIDENCE, confidence)?;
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
        self.check(&k::FILTER_LAMBDA, self.filter.lambda)?;
        if let Some([lo, hi]) = self.filter.support {
            self.check_each(&k::FILTER_SUPPORT, &[lo, hi])?;
            if lo > hi {
                return Err(self.invalid(k::FILTER_SUPPORT.key, [lo, hi], "needs lo ≤ hi"));
            }
        }
        let n = self.filter.n_samples;
        if let Err(reason) = k::FILTER_N_SAMPLES.rule.check(n as f64) {
            return Err(self.invalid(k::FILTER_N_SAMPLES.key, n, &reason));
        }
        for g in &self.filter.gains {
            if let Err((_, reason)) = k::FILTER_GAINS.rule.check_each(g) {
                return Err(self.invalid(k::FILTER_GAINS.key, g, &reason));
            }
        }
        // δ is read by sample-var only, but a bad one is refused whatever the measure,
        // before any episode runs (a batch's planning stops on it, not every episode).
        if let Some(d) = self.filter.delta {
            self.check(&k::FILTER_DELTA, d)?;
        }
        self.check(&k::FILTER_SLACK_PENALTY, self.filter.slack_penalty)
    }

    /// The QP's weights and CLF rate.
    fn validate_qp_weights(&self) -> Result<(), ScenarioError> {
        self.check(&k::QP_Q_DELTA, self.qp.q_delta)?;
        self.check(&k::QP_CLF_RATE, self.qp.clf_rate)?;
        self.check_each(&k::QP_Q_U, &self.qp.q_u)?;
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
            self.check_each(&k::GOAL_STATE, &g.state)?;
            // Every robot's goal check reads the position (x, y) from it.
            if g.state.len() < 2 {
                return Err(self.invalid(
                    "goal.state",
                    &g.state,
                    "needs at least the position (x, y): 2 entries or more",
                ));
            }
            self.check(&k::GOAL_TOLERANCE_M, g.tolerance_m)?;
        }
        if let Some(r) = &self.reference {
            self.check(&k::REFERENCE_RADIUS, r.radius)?;
            self.check_each(&k::REFERENCE_CENTRE, &r.centre)?;
            self.check(&k::REFERENCE_OMEGA, r.omega)?;
            self.check(&k::REFERENCE_PHASE, r.phase)?;
        }
        if let Some(t) = &self.tracker {
            for (key, v) in [
                (&k::TRACKER_KP, t.kp),
                (&k::TRACKER_KD, t.kd),
                (&k::TRACKER_K_THETA, t.k_theta),
                (&k::TRACKER_K_OMEGA, t.k_omega),
            ] {
                self.check(key, v)?;
            }
        }
        Ok(())
    }

    /// At least one gain pair, and a measure that builds from the filter settings.
    fn validate_gains_and_measure(&self) -> Result<(), ScenarioError> {
        if self.filter.gains.is_empty() {
            return Err(self.invalid(
                k::FILTER_GAINS.key,
                &self.filter.gains,
                crate::filter::FilterConfig::GAINS_NEEDED,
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

    /// Both noise laws and every obstacle (`n` the state's length).
    fn validate_noise_and_obstacles(&self, n: usize) -> Result<(), ScenarioError> {
        use crate::barrier::BarrierSpec;
        self.controller_noise.validate().map_err(|e| {
            self.invalid("controller_noise", &self.controller_noise, &e.to_string())
        })?;
        self.true_noise
            .validate()
            .map_err(|e| self.invalid("true_noise", &self.true_noise, &e.to_string()))?;
        let mjcf = self.robot == Robot::Mjcf;
        for o in &self.obstacles {
            if let crate::barrier::BarrierSpec::Geometry(g) = o {
                // Built through MuJoCo (drcbf-sim); here its fields and its robot.
                g.check()
                    .map_err(|e| self.invalid("obstacles", o.name(), &e.to_string()))?;
                if self.robot != Robot::Mjcf {
                    return Err(self.invalid(
                        "obstacles",
                        o.name(),
                        "a geometry barrier (kind = \"geometry\") measures MuJoCo's distance between an MJCF robot's geoms and an obstacle: it needs robot = \"mjcf\"",
                    ));
                }
                continue;
            }
            // A joint limit is built from the MJCF (its joint's addresses and range):
            // its own numbers are checked here, the joint by the physics layer.
            if let BarrierSpec::JointLimit { min, max, .. } = o {
                if !mjcf {
                    return Err(self.invalid(
                        "obstacles",
                        o.name(),
                        "a joint limit needs an MJCF robot (robot = \"mjcf\"); for a built-in robot bound a state entry with kind = \"state-bound\"",
                    ));
                }
                self.check_bounds(o.name(), *min, *max)?;
                continue;
            }
            // A box's radius is grown by the robot's before it is built (0 is then no
            // contact): its parameters are checked with some radius.
            let checked = match o {
                BarrierSpec::Box { radius, .. } if *radius >= 0.0 => o.inflated(1.0),
                _ => o.clone(),
            };
            checked
                .build()
                .map_err(|e| self.invalid("obstacles", o.name(), &e.to_string()))?;
            match o {
                BarrierSpec::Sphere { .. } if !mjcf => {
                    return Err(self.invalid(
                        "obstacles",
                        o.name(),
                        "a sphere needs a robot with a 3-D position (robot = \"mjcf\"); the built-in robots are planar",
                    ));
                }
                BarrierSpec::HalfPlane { normal, .. } if !mjcf && normal.len() != 2 => {
                    return Err(self.invalid(
                        "obstacles[].normal",
                        normal,
                        &format!(
                            "obstacle `{}`: the {} is planar: a half-plane's normal has 2 entries (3 only for an MJCF robot's 3-D point)",
                            o.name(),
                            self.robot.label()
                        ),
                    ));
                }
                BarrierSpec::StateBound { index, .. } if *index >= n => {
                    return Err(self.invalid(
                        "obstacles[].index",
                        index,
                        &format!(
                            "obstacle `{}`: the state has {n} entries (index 0 ..= {})",
                            o.name(),
                            n.saturating_sub(1)
                        ),
                    ));
                }
                _ => {}
            }
        }
        Ok(())
    }

    /// A joint limit's optional `min < max` (both finite).
    fn check_bounds(
        &self,
        name: &str,
        min: Option<f64>,
        max: Option<f64>,
    ) -> Result<(), ScenarioError> {
        for (key, v) in [("obstacles[].min", min), ("obstacles[].max", max)] {
            if let Some(v) = v.filter(|v| !v.is_finite()) {
                return Err(self.invalid(key, v, &format!("obstacle `{name}`: must be finite")));
            }
        }
        if let (Some(lo), Some(hi)) = (min, max) {
            if lo >= hi {
                return Err(self.invalid(
                    "obstacles[].min",
                    lo,
                    &format!("obstacle `{name}`: must be < max = {hi}"),
                ));
            }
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
                if !matches!(self.robot, Robot::PlanarQuadcopter | Robot::Mjcf)
                    && self.goal.is_none()
                {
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
                (&k::PF_MAX_LEAD_RAD, pf.max_lead_rad),
                (&k::PF_MAX_ERROR_M, pf.max_error_m),
                (&k::PF_STUCK_SPEED_MPS, pf.stuck_speed_mps),
                (&k::PF_STUCK_SECS, pf.stuck_secs),
                (&k::PF_STUCK_WINDOW_SECS, pf.stuck_window_secs),
                (&k::PF_STUCK_PROGRESS_M, pf.stuck_progress_m),
            ] {
                self.check(key, v)?;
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
                    "robot = \"mjcf\" needs an [mjcf] table naming the guarded point (mjcf.site, mjcf.body or mjcf.geom)",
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
        let named: Vec<&str> = [
            ("mjcf.site", &m.site),
            ("mjcf.body", &m.body),
            ("mjcf.geom", &m.geom),
        ]
        .into_iter()
        .filter_map(|(k, n)| n.as_ref().map(|_| k))
        .collect();
        match (named.len(), m.point()) {
            (1, Some((_, name))) if !name.is_empty() => {}
            (1, Some((kind, name))) => {
                return Err(self.invalid(
                    &format!("mjcf.{}", kind.label()),
                    name,
                    &format!("must name a {} of the model", kind.label()),
                ))
            }
            (0, _) => {
                return Err(self.invalid(
                    "mjcf.site",
                    "missing",
                    "name the guarded point: mjcf.site, mjcf.body or mjcf.geom",
                ))
            }
            _ => {
                return Err(self.invalid(
                    &named.join(", "),
                    "set",
                    "name one guarded point: only one of mjcf.site, mjcf.body and mjcf.geom",
                ))
            }
        }
        let n = self.initial_state.len();
        if n < 2 {
            return Err(self.invalid(
                "initial_state",
                &self.initial_state,
                "an MJCF robot's state is (qpos, qvel): at least 2 entries",
            ));
        }
        self.check(&k::MJCF_KP, m.kp)?;
        self.check(&k::MJCF_KD, m.kd)?;
        self.check(&k::MJCF_ATTITUDE_KP, m.attitude_kp)?;
        self.check(&k::MJCF_ATTITUDE_KD, m.attitude_kd)?;
        if let Some(r) = m.point_radius_m {
            self.check(&k::MJCF_POINT_RADIUS_M, r)?;
        }
        match m.nominal {
            crate::scenario::MjcfNominal::JointPd | crate::scenario::MjcfNominal::Lqr => {
                // One target per qpos entry (n / 2 for hinges and slides; the
                // episode checks the model's nq).
                if m.q_target.is_empty() || m.q_target.len() >= n {
                    return Err(self.invalid(
                        k::MJCF_Q_TARGET.key,
                        &m.q_target,
                        &format!(
                            "the {} nominal needs one target per qpos entry (fewer than the state's {n})",
                            if m.nominal == crate::scenario::MjcfNominal::Lqr { "lqr" } else { "joint-pd" }
                        ),
                    ));
                }
                self.check_each(&k::MJCF_Q_TARGET, &m.q_target)?;
            }
            crate::scenario::MjcfNominal::SitePd | crate::scenario::MjcfNominal::Quadrotor => {}
        }
        match &self.goal {
            Some(g) if matches!(g.state.len(), 2 | 3) && g.state.iter().all(|v| v.is_finite()) => {}
            Some(g) => {
                return Err(self.invalid(
                    "goal.state",
                    &g.state,
                    "an MJCF robot's goal is a position (x, y) or (x, y, z) of its guarded point",
                ))
            }
            None if matches!(
                m.nominal,
                crate::scenario::MjcfNominal::JointPd | crate::scenario::MjcfNominal::Lqr
            ) => {}
            None => {
                return Err(self.invalid(
                    "goal",
                    "missing",
                    "the site-pd and quadrotor nominals need a goal for the guarded point (or use nominal = \"joint-pd\" with q_target)",
                ));
            }
        }
        if self.qp.objective != QpObjective::MinNorm {
            return Err(self.invalid(
                "qp.objective",
                "clf",
                "an MJCF robot uses the min-norm objective (its nominal is [mjcf].nominal)",
            ));
        }
        if let Some(o) = self.obstacles.iter().find(|o| {
            !matches!(
                o,
                crate::barrier::BarrierSpec::Circle { .. }
                    | crate::barrier::BarrierSpec::Sphere { .. }
                    | crate::barrier::BarrierSpec::Geometry(_)
                    | crate::barrier::BarrierSpec::HalfPlane { .. }
                    | crate::barrier::BarrierSpec::StateBound { .. }
                    | crate::barrier::BarrierSpec::JointLimit { .. }
            )
        }) {
            return Err(self.invalid(
                "obstacles",
                o.name(),
                "an MJCF robot's barriers are circles (x, y), spheres (x, y, z) or half-planes on its guarded point, joint limits and state bounds, or geometry barriers between its geoms and an obstacle (kind = \"circle\", \"sphere\", \"half-plane\", \"joint-limit\", \"state-bound\" or \"geometry\"; a box is a geometry barrier with shape = \"box\")",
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
        if self.world.realise != Realise::Off {
            if let Some(o) = self.obstacles.iter().find(|o| {
                matches!(
                    o,
                    crate::barrier::BarrierSpec::HalfPlane { .. }
                        | crate::barrier::BarrierSpec::StateBound { .. }
                        | crate::barrier::BarrierSpec::JointLimit { .. }
                        | crate::barrier::BarrierSpec::Box { .. }
                )
            }) {
                return Err(self.invalid(
                    "world.realise",
                    if self.world.realise == Realise::PerStep {
                        "per-step"
                    } else {
                        "per-episode"
                    },
                    &format!(
                        "realises discs only; obstacle `{}` is a half-plane, a box or a bound (use world.realise = \"off\")",
                        o.name()
                    ),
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

    /// `initial_jitter`: none, or `n` half-widths in its declared range (a wider one
    /// would overflow the uniform draw; no state is that far from its start).
    fn validate_jitter(&self, n: usize) -> Result<(), ScenarioError> {
        if !self.initial_jitter.is_empty() && self.initial_jitter.len() != n {
            return Err(self.invalid(
                k::INITIAL_JITTER.key,
                &self.initial_jitter,
                &format!("needs {n} entries (or none)"),
            ));
        }
        self.check_each(&k::INITIAL_JITTER, &self.initial_jitter)
    }

    /// The gusts' times, forces and torques.
    fn validate_gusts(&self) -> Result<(), ScenarioError> {
        for g in &self.gusts {
            self.check(&k::GUST_START_SECS, g.start_secs)?;
            self.check(&k::GUST_DURATION_SECS, g.duration_secs)?;
            self.check_each(&k::GUST_FORCE, &g.force)?;
            self.check(&k::GUST_TORQUE, g.torque)?;
        }
        Ok(())
    }
}
