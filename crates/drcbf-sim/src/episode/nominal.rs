//! The scenario's nominal controller: the quadcopter's tracker or circle
//! follower, the diff-drive's go-to-goal, or an MJCF robot's PD, and the robot's
//! planar position as the nominal sees it.

use drcbf_core::control::{CircleFollower, LookAheadGoToGoal, QuadcopterTracker};
use drcbf_core::scenario::{QpObjective, Robot, Scenario};

use super::error::EpisodeError;
use super::mjcf::{self, MjcfNominalController};
use crate::SharedModel;

/// The nominal controller of the scenario, if any, and its input buffer.
pub(super) struct Nominal {
    tracker: Option<QuadcopterTracker>,
    /// Path following: the quadcopter's nominal tracks the circle by progress, not time.
    follower: Option<CircleFollower>,
    /// The diff-drive's min-norm nominal: go to the goal with its look-ahead point.
    goto: Option<LookAheadGoToGoal>,
    /// An MJCF robot's nominal (site or joint PD through its derived model).
    mjcf: Option<MjcfNominalController>,
    /// The nominal input, kept across steps (no per-step allocation).
    buf: Vec<f64>,
}

impl Nominal {
    /// The quadcopter's tracker of the scenario's reference (`None` for the others).
    pub(super) fn tracker(
        scn: &Scenario,
        shared: &SharedModel,
    ) -> Result<Option<QuadcopterTracker>, EpisodeError> {
        Ok(match scn.robot {
            Robot::PlanarQuadcopter => {
                let p = shared.quadcopter_params()?;
                let reference = scn
                    .reference
                    .ok_or_else(|| EpisodeError::Mismatch("quadcopter needs a reference".into()))?;
                Some(QuadcopterTracker {
                    reference,
                    gains: scn.tracker.unwrap_or_default(),
                    params: p,
                })
            }
            Robot::Unicycle | Robot::DiffDrive | Robot::Mjcf => None,
        })
    }

    /// The nominal of the scenario, given its `tracker`, from the start `x0`.
    pub(super) fn new(
        scn: &Scenario,
        shared: &SharedModel,
        tracker: Option<QuadcopterTracker>,
        x0: [f64; 2],
    ) -> Result<Self, EpisodeError> {
        let follower = match (&tracker, &scn.path_following) {
            (Some(tr), Some(pf)) => Some(CircleFollower::new(
                *tr,
                pf.max_lead_rad,
                pf.max_error_m,
                scn.control_dt_secs,
                x0,
            )),
            _ => None,
        };
        let goto = match (scn.robot, scn.qp.objective, &scn.goal) {
            (Robot::DiffDrive, QpObjective::MinNorm, Some(goal)) => Some(LookAheadGoToGoal {
                goal: [goal.state[0], goal.state[1]],
                gain: 1.0,
                params: shared.diffdrive_params()?,
            }),
            _ => None,
        };
        let mjcf = match scn.robot {
            Robot::Mjcf => {
                let model = mjcf::controller_model(scn, shared)?;
                Some(MjcfNominalController::new(scn, &model)?)
            }
            _ => None,
        };
        Ok(Self {
            tracker,
            follower,
            goto,
            mjcf,
            buf: Vec::new(),
        })
    }

    /// The robot's planar position at the state `x`.
    pub(super) fn position(&self, x: &[f64]) -> [f64; 2] {
        match &self.mjcf {
            Some(m) => m.position(x),
            None => [x[0], x[1]],
        }
    }

    /// The robot's planar position at the state `x` and the guarded point's world
    /// position (see [`super::StepView::guarded_point`]): the MJCF site's, or the
    /// planar position placed in the world by `kind`.
    pub(super) fn locate(&self, kind: Robot, x: &[f64]) -> ([f64; 2], [f64; 3]) {
        match &self.mjcf {
            Some(m) => {
                let p = m.point(x);
                ([p[0], p[1]], p)
            }
            None => ([x[0], x[1]], kind.plane_to_world([x[0], x[1]])),
        }
    }

    /// The nominal input at time `t` for the observed state `x_obs`, if any.
    pub(super) fn input(&mut self, t: f64, x_obs: &[f64]) -> Option<&[f64]> {
        if let Some(m) = &self.mjcf {
            m.control(x_obs, &mut self.buf);
            return Some(&self.buf[..]);
        }
        let has_nom = match self.follower.as_mut() {
            Some(f) => copy_into(&mut self.buf, &f.control(x_obs)),
            None => match (&self.tracker, &self.goto) {
                (Some(tr), _) => copy_into(&mut self.buf, &tr.control(t, x_obs)),
                (None, Some(g)) => copy_into(&mut self.buf, &g.control(x_obs)),
                (None, None) => false,
            },
        };
        has_nom.then_some(&self.buf[..])
    }
}

/// Copies `src` into `dst` (reusing its capacity); true, for the "some nominal" flag.
fn copy_into(dst: &mut Vec<f64>, src: &[f64]) -> bool {
    dst.clear();
    dst.extend_from_slice(src);
    true
}
