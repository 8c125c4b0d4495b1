//! What a measure is evaluated on ([`RiskInput`]), how ([`EvalPath`]), and what
//! comes back ([`RiskEstimate`], [`SolveStatus`]).

use std::time::Duration;

/// How to evaluate a measure; spelled `closed-form` / `program` in scenario files,
/// on the command line and in outputs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum EvalPath {
    /// The closed form (every measure here has one).
    #[default]
    ClosedForm,
    /// The measure's convex program, solved by Clarabel; π from its duals.
    Program,
}

impl EvalPath {
    /// Both paths, in the order the command line lists them.
    pub const ALL: [EvalPath; 2] = [Self::ClosedForm, Self::Program];

    /// The spelling (`closed-form`, `program`).
    pub fn as_str(&self) -> &'static str {
        match self {
            Self::ClosedForm => "closed-form",
            Self::Program => "program",
        }
    }
}

impl std::str::FromStr for EvalPath {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Self::ALL
            .into_iter()
            .find(|p| p.as_str() == s)
            .ok_or_else(|| format!("unknown path `{s}` (closed-form or program)"))
    }
}

/// The samples a measure is evaluated on.
#[derive(Debug, Clone, Copy)]
pub struct RiskInput<'a> {
    /// Per-sample values `c_m`.
    pub values: &'a [f64],
    /// Probability weights `p_m ≥ 0`, summing to 1 within 1e-9; `None` = uniform.
    pub weights: Option<&'a [f64]>,
    /// Additive noise samples `w_m` (`c_m = h_m + w_m`), needed by support-aware
    /// measures (PaperCase2, WassersteinPenalty, WassersteinBall with a support).
    pub noise: Option<&'a [f64]>,
    /// σ ≥ 0: the ball radius on `c` is `σ ε` (state-dependent noise `w = σ(x) ξ`).
    pub radius_scale: f64,
}

impl<'a> RiskInput<'a> {
    /// Values only, uniform weights, radius scale 1.
    pub fn new(values: &'a [f64]) -> Self {
        Self {
            values,
            weights: None,
            noise: None,
            radius_scale: 1.0,
        }
    }
    /// With probability weights.
    pub fn with_weights(mut self, weights: &'a [f64]) -> Self {
        self.weights = Some(weights);
        self
    }
    /// With the additive noise samples `w_m`.
    pub fn with_noise(mut self, noise: &'a [f64]) -> Self {
        self.noise = Some(noise);
        self
    }
    /// With the radius scale σ.
    pub fn with_radius_scale(mut self, sigma: f64) -> Self {
        self.radius_scale = sigma;
        self
    }
}

/// How an estimate was obtained.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize)]
pub enum SolveStatus {
    /// A closed form.
    #[default]
    ClosedForm,
    /// Clarabel, with its status (`Solved` or `AlmostSolved`) and iterations.
    Clarabel {
        /// Clarabel's status (serialised as its name).
        #[serde(serialize_with = "crate::diffopt::serialize_status")]
        status: clarabel::solver::SolverStatus,
        /// Interior-point iterations.
        iterations: u32,
    },
}

/// A risk value with its sensitivities (see the module docs for their meaning).
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct RiskEstimate {
    /// ρ(c).
    pub value: f64,
    /// The VaR η at the optimum, where the measure has one.
    pub var: Option<f64>,
    /// π_m = ∂ρ/∂c_m in input order (support bounds on c held fixed).
    pub pi: Vec<f64>,
    /// ∂ρ/∂r, r = σε the effective radius (0 where no radius enters).
    pub d_radius: f64,
    /// ∂ρ/∂c_hi, a common shift of the upper support bounds on c.
    pub d_support_hi: f64,
    /// ∂ρ/∂c_lo, a common shift of the lower support bounds on c.
    pub d_support_lo: f64,
    /// The moment forms' mean, standard deviation and score, for their Hessian
    /// ([`SpreadCurvature`](super::SpreadCurvature)); `None` for every other measure.
    #[serde(skip)]
    pub spread: Option<super::Spread>,
    /// Which path produced the numbers.
    pub path: EvalPath,
    /// Closed form, or Clarabel's status and iterations.
    pub status: SolveStatus,
    /// Wall time of the evaluation (Clarabel's solve time on the program path).
    pub solve_time: Duration,
    /// The optimal η or the dual weights are not unique (ties across the VaR
    /// boundary, integral (1−α)N, the ball's cap switch, a sample on the bound that
    /// decides PaperCase2): `π` is then one valid subgradient.
    pub nonunique: bool,
}
