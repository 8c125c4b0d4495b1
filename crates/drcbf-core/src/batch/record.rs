//! One line of the results file: the job, its identity, its metrics and timings.

use super::*;

/// One line of the results file.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct EpisodeRecord {
    /// Unique key.
    pub key: String,
    /// Cell (key without the seed).
    pub cell: String,
    /// The job.
    pub job: Job,
    /// What the record was computed from; default (format 0) in older records.
    #[serde(default)]
    pub identity: Identity,
    /// W1 distance of the true noise to the nominal (`null`/NaN: the set-up
    /// failed before it was known).
    #[serde(with = "nonfinite")]
    pub shift_w1: f64,
    /// Metrics (see [`crate::metrics::EpisodeSummary`]); `timing` holds the
    /// machine-dependent ones.
    pub metrics: Metrics,
    /// Latencies (machine dependent, excluded from determinism checks).
    pub timing: Timing,
    /// Downsampled planar trajectory, when kept.
    #[serde(default, with = "nonfinite::trajectory")]
    pub trajectory: Option<Vec<[f32; 2]>>,
    /// The scene the episode ran in, as reports draw it (with its trajectory;
    /// absent in records written before scenes were recorded).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scene: Option<EpisodeScene>,
    /// The shard `k/n` of the run that wrote the record (`--shard`); absent for an
    /// unsharded run and in records written before shards were recorded. `merge`
    /// reads it to find a missing shard.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shard: Option<ShardTag>,
}

/// Shard `k` of `n` (1 ≤ k ≤ n).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub struct ShardTag {
    /// This shard, from 1.
    pub k: usize,
    /// How many shards the grid was split into.
    pub n: usize,
}

/// What a report draws of an episode's world, written into its record so a
/// report never reloads a scenario or a model (which may have changed since).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeScene {
    /// Obstacles as discs in the plane: nominal centre and radius \[m\].
    pub obstacles: Vec<EpisodeSceneObstacle>,
    /// Half-width of the noisy band drawn around each obstacle: twice the
    /// controller noise's standard deviation \[m\].
    #[serde(with = "nonfinite")]
    pub noise_band_m: f64,
    /// Radius of the robot's collision geometry \[m\] (obstacles are drawn grown by it).
    #[serde(with = "nonfinite")]
    pub robot_radius_m: f64,
    /// Initial position `(x, y)`.
    pub start: [f64; 2],
    /// Goal position, if the scenario has one.
    pub goal: Option<[f64; 2]>,
    /// The reference circle, if the scenario tracks one.
    pub reference: Option<crate::control::CircularReference>,
}

/// One obstacle of a [`EpisodeScene`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeSceneObstacle {
    /// Name.
    pub name: String,
    /// Nominal centre `(x, y)` \[m\].
    pub centre: [f64; 2],
    /// Nominal radius \[m\].
    pub radius_m: f64,
}

impl EpisodeScene {
    /// The scene of `scn` for a robot of collision radius `robot_radius_m`
    /// (obstacles whose barrier does not build are left out, as they were never run).
    pub fn of(scn: &Scenario, robot_radius_m: f64) -> Self {
        EpisodeScene {
            obstacles: scn
                .obstacles
                .iter()
                .filter_map(|o| {
                    let (centre, radius_m) = crate::barrier::disc(o.build().ok()?.as_ref())?;
                    Some(EpisodeSceneObstacle {
                        name: o.name().to_owned(),
                        centre,
                        radius_m,
                    })
                })
                .collect(),
            noise_band_m: 2.0 * scn.controller_noise.std_dev(),
            robot_radius_m,
            start: [
                scn.initial_state.first().copied().unwrap_or(f64::NAN),
                scn.initial_state.get(1).copied().unwrap_or(f64::NAN),
            ],
            goal: scn.goal.as_ref().map(|g| [g.state[0], g.state[1]]),
            reference: scn.reference,
        }
    }
}

/// Declares [`Metrics`]: the fields of the first list have the name, type and
/// meaning of the [`crate::metrics::EpisodeSummary`] field they are copied from
/// (the copy is generated, so a field is named once); the second list is
/// computed from the summary by [`Metrics::from_summary`].
macro_rules! metrics {
    (
        copied { $( $(#[$cm:meta])* $cf:ident : $ct:ty, )* }
        derived { $( $(#[$dm:meta])* $df:ident : $dt:ty, )* }
    ) => {
        /// Deterministic per-episode metrics.
        #[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
        pub struct Metrics {
            $( $(#[$cm])* pub $cf: $ct, )*
            $( $(#[$dm])* pub $df: $dt, )*
        }
        impl Metrics {
            /// The summary's fields of the first list, and the derived ones.
            fn with_derived(s: &crate::metrics::EpisodeSummary, d: Derived) -> Self {
                Self {
                    $( $cf: s.$cf.clone(), )*
                    $( $df: d.$df, )*
                }
            }
        }

        /// The computed fields of [`Metrics`].
        struct Derived {
            $( $df: $dt, )*
        }
    };
}

metrics! {
    copied {
        /// goal | timeout | collision | failed
        outcome: Outcome,
        /// Why.
        reason: String,
        /// Steps.
        steps: usize,
        /// Minimum clearance \[m\] (`null`/NaN: no obstacle, or no step).
        #[serde(with = "nonfinite")]
        min_clearance_m: f64,
        /// Max over steps of the true violation probability (`null`/NaN: no step
        /// or no obstacle).
        #[serde(with = "nonfinite")]
        max_p_violation: f64,
        /// Mean over steps (`null`/NaN as above).
        #[serde(with = "nonfinite")]
        mean_p_violation: f64,
        /// Steps in contact.
        collision_steps: usize,
        /// Time to goal \[s\].
        time_to_goal_secs: Option<f64>,
        /// Tracking RMSE \[m\].
        tracking_rmse_m: Option<f64>,
        /// Path length \[m\].
        #[serde(with = "nonfinite")]
        path_length_m: f64,
        /// Control effort.
        #[serde(with = "nonfinite")]
        control_effort: f64,
        /// Relaxed-QP steps.
        relaxed_steps: u64,
        /// Fallback steps.
        fallback_steps: u64,
        /// Steps where the filter's own R(x) > 0 (fresh samples re-estimate it).
        #[serde(default)]
        risk_positive_steps: usize,
        /// Obstacle-steps where the premise of the DR guarantee held
        /// ([`crate::premise::PremiseStep`]).
        #[serde(default)]
        premise_held: usize,
        /// Obstacle-steps where it failed.
        #[serde(default)]
        premise_failed: usize,
        /// Obstacle-steps where it could not be decided (planar noise).
        #[serde(default, skip_serializing_if = "crate::batch::record::is_zero")]
        premise_undecided: usize,
        /// Obstacle-steps with the premise held and P_true > 1 − α (must be 0).
        #[serde(default)]
        theorem_violations: usize,
        /// Obstacle-steps with the premise failed and P_true > 1 − α.
        #[serde(default)]
        violations_outside_premise: usize,
        /// Obstacle-steps where the premise on the support held (the world's law
        /// clamped onto the declared support within ε of the samples, R ≤ 0).
        #[serde(default)]
        premise_on_support_held: usize,
        /// Obstacle-steps with it held and P_true > 1 − α + P(w ∉ support) (must be 0).
        #[serde(default)]
        support_bound_violations: usize,
        /// Obstacle-steps measured against realised geometry (`world.realise`).
        #[serde(default)]
        realised_steps: usize,
        /// Physical violations among them (MuJoCo's signed distance < 0).
        #[serde(default)]
        realised_violations: usize,
        /// `Σ P_true` over them (expected physical violations).
        #[serde(default, with = "nonfinite")]
        realised_expected: f64,
        /// `Σ P_true(1 − P_true)` over them.
        #[serde(default, with = "nonfinite")]
        realised_variance: f64,
        /// Obstacle-steps of the CVaR check (premise held, the world's CVaR exact).
        #[serde(default)]
        cvar_checked_steps: usize,
        /// Of those, the world's CVaR above R beyond rounding (must be 0).
        #[serde(default)]
        cvar_check_violations: usize,
        /// Mean of `R − CVaR_world` over them (NaN without any).
        #[serde(default, with = "nonfinite")]
        mean_cvar_slack: f64,
        /// The smallest `R − CVaR_world` (NaN without any).
        #[serde(default, with = "nonfinite")]
        min_cvar_slack: f64,
        /// Largest `P_true` at the state read over the premise-held steps (`None`:
        /// the premise never held).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        max_p_premise_held: Option<f64>,
        /// A baseline measure's own premise and promise
        /// ([`crate::metrics::baselines::BaselineCheck`]).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        baseline: Option<crate::metrics::baselines::BaselineCheck>,
    }
    derived {
        /// Success: goal reached (go-to-goal) or full run without collision (tracking).
        success: bool,
        /// Fraction of steps with P_true > 1 − α.
        #[serde(with = "nonfinite")]
        frac_steps_above: f64,
        /// Mean W1 between the world's law and the controller's samples (`None` when
        /// not evaluated, e.g. 2-D noise).
        #[serde(default)]
        mean_w1_to_samples: Option<f64>,
        /// Largest of them.
        #[serde(default)]
        max_w1_to_samples: Option<f64>,
        /// A fingerprint of the trajectory (steps, path length, clearance, effort, bit
        /// for bit): episodes with equal fingerprints drove the same path, e.g. the same
        /// seed re-scored under another shift when the samples come from the nominal
        /// model. The report counts distinct ones and puts intervals over them only.
        #[serde(default)]
        trajectory_fingerprint: u64,
    }
}
impl Metrics {
    /// The metrics of an episode whose scenario declares a goal or not
    /// (`has_goal`: a timeout is then no success).
    pub fn from_summary(s: &crate::metrics::EpisodeSummary, has_goal: bool) -> Self {
        let success = match s.outcome {
            Outcome::Goal => true,
            Outcome::Timeout => !has_goal,
            _ => false,
        };
        // FNV-1a over the bit patterns: stable across runs and machines.
        let mut fingerprint: u64 = 0xcbf2_9ce4_8422_2325;
        for v in [
            s.steps as u64,
            s.path_length_m.to_bits(),
            s.min_clearance_m.to_bits(),
            s.control_effort.to_bits(),
        ] {
            for b in v.to_le_bytes() {
                fingerprint = (fingerprint ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
            }
        }
        let w1 = s.mean_w1_to_samples.is_finite();
        Self::with_derived(
            s,
            Derived {
                success,
                frac_steps_above: if s.steps > 0 {
                    s.steps_violating as f64 / s.steps as f64
                } else {
                    0.0
                },
                trajectory_fingerprint: fingerprint,
                mean_w1_to_samples: w1.then_some(s.mean_w1_to_samples),
                max_w1_to_samples: w1.then_some(s.max_w1_to_samples),
            },
        )
    }
}

/// Machine-dependent numbers.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct Timing {
    /// Filter latency p50 \[µs\] (`null`/NaN: no filter step ran).
    #[serde(with = "nonfinite")]
    pub latency_p50_us: f64,
    /// Filter latency p99 \[µs\] (`null`/NaN as above).
    #[serde(with = "nonfinite")]
    pub latency_p99_us: f64,
    /// Wall time of the whole episode \[ms\].
    #[serde(with = "nonfinite")]
    pub episode_ms: f64,
}

pub(crate) fn is_zero(v: &usize) -> bool {
    *v == 0
}
