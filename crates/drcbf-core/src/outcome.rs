//! Why an episode ended: the episode's verdict, and the `outcome` of a batch record.

use serde::{Deserialize, Serialize};

/// Why an episode ended; spelled `goal`, `timeout`, `collision`, `failed` in
/// summaries and batch records.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Outcome {
    /// Reached the goal (go-to-goal scenarios).
    Goal,
    /// Ran for the whole duration (the normal end of a tracking scenario).
    Timeout,
    /// A MuJoCo contact between the robot and an obstacle.
    Collision,
    /// The state or the simulation became non-finite / unstable, or the filter
    /// failed; also a record whose episode could not be set up (the default: a
    /// record holds no result until an episode gives it one).
    #[default]
    Failed,
}

impl Outcome {
    /// Short label.
    pub fn as_str(&self) -> &'static str {
        match self {
            Outcome::Goal => "goal",
            Outcome::Timeout => "timeout",
            Outcome::Collision => "collision",
            Outcome::Failed => "failed",
        }
    }
}
