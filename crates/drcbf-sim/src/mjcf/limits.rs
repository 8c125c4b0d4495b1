//! Actuator force limits as state-dependent bounds on the controls.
//!
//! MuJoCo computes an actuator's scalar force `y = gain(l, l̇) u + bias(l, l̇)` and then
//! clips it, in this order: to its tendon's `actuatorfrcrange` `T` (a scaling of the
//! summed tendon force, a clip when one actuator drives the tendon), to its own
//! `forcerange` `F`; the generalised force of a joint with `actuatorfrcrange` `J` is
//! clipped last, after the actuator-level gravity compensation `c` is added:
//! `qfrc = clip_J(r · clip_F(clip_T(y)) + c)` for the one actuator with moment `r` on
//! the joint. In the actuator's own force that last clip is `clip_{J'}` with
//! `J' = [(J_lo − c)/r, (J_hi − c)/r]` (ends swapped for `r < 0`).
//!
//! A composition of clips of one scalar is again one: `clip_B ∘ clip_A = clip_{A ∩ B}`
//! when `A ∩ B ≠ ∅`, and the constant `clip_B(A)` (the end of `B` nearest to `A`)
//! when not. So the force is `clip_K(y)` for one interval `K = [k_lo, k_hi]` (or a
//! constant), and `y ∈ K` is the linear bound on the control
//! `u ∈ [(k_lo − bias)/gain, (k_hi − bias)/gain]` (ends swapped for `gain < 0`),
//! intersected with `ctrlrange`. Inside it the force is exactly `gain u + bias`; if
//! the intersection has no interior the force is the same constant for every control
//! of `ctrlrange` ([`Law::Saturated`]).

use mujoco_rs::prelude::{MjModel, MjtJoint, MjtObjBase, MjtTrn, MjtWrap};

use super::layout::{name_of, Input};
use super::MjcfError;

/// The force limits acting on one input's scalar force, in MuJoCo's order.
#[derive(Debug, Clone, Default)]
pub(super) struct ForceClip {
    /// The driven tendon's `actuatorfrcrange` (this input is its only actuator).
    pub(super) tendon: Option<[f64; 2]>,
    /// The actuator's `forcerange`.
    pub(super) force: Option<[f64; 2]>,
    /// The driven joint's `actuatorfrcrange` (this input is its only actuator).
    pub(super) joint: Option<JointClip>,
}

/// A joint's `actuatorfrcrange` on the generalised force of its one actuator.
#[derive(Debug, Clone)]
pub(super) struct JointClip {
    /// The joint's dof.
    pub(super) dof: usize,
    /// `[J_lo, J_hi]`.
    pub(super) range: [f64; 2],
    /// The actuator's moment on the dof (its `gear`).
    pub(super) moment: f64,
    /// Whether MuJoCo adds this dof's gravity compensation before the clip.
    pub(super) gravcomp: bool,
}

/// A joint with `actuatorfrcrange` that no actuator drives: its generalised actuator
/// force (the gravity compensation, or 0) is clipped as it is.
#[derive(Debug, Clone)]
pub(super) struct UndrivenClip {
    pub(super) dof: usize,
    pub(super) range: [f64; 2],
}

/// The force law of one input at one state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Law {
    /// `force = gain u + bias` for `u ∈ [lo, hi]` (a sub-interval of `ctrlrange`).
    Affine {
        gain: f64,
        bias: f64,
        lo: f64,
        hi: f64,
    },
    /// `force` for every `u` of `ctrlrange`: the actuator is saturated.
    Saturated { force: f64 },
}

/// `clip_A` for an interval `A`, or a constant.
#[derive(Debug, Clone, Copy)]
enum Clip {
    Range(f64, f64),
    Const(f64),
}

impl Clip {
    /// `clip_[lo, hi] ∘ self`.
    fn then(self, lo: f64, hi: f64) -> Clip {
        match self {
            Clip::Range(_, b) if b < lo => Clip::Const(lo),
            Clip::Range(a, _) if a > hi => Clip::Const(hi),
            Clip::Range(a, b) => Clip::Range(a.max(lo), b.min(hi)),
            Clip::Const(c) => Clip::Const(c.clamp(lo, hi)),
        }
    }
}

impl ForceClip {
    /// Any limit at all.
    pub(super) fn any(&self) -> bool {
        self.tendon.is_some() || self.force.is_some() || self.joint.is_some()
    }

    /// The law of `y = gain u + bias` on `u ∈ ctrl`, with `gravcomp` the joint's
    /// actuator-level gravity compensation (read only if the joint clip has one).
    pub(super) fn law(&self, gain: f64, bias: f64, ctrl: [f64; 2], gravcomp: f64) -> Law {
        let [cl, ch] = ctrl;
        if !self.any() {
            return Law::Affine {
                gain,
                bias,
                lo: cl,
                hi: ch,
            };
        }
        let mut k = Clip::Range(f64::NEG_INFINITY, f64::INFINITY);
        for [lo, hi] in [self.tendon, self.force].into_iter().flatten() {
            k = k.then(lo, hi);
        }
        if let Some(j) = &self.joint {
            let c = if j.gravcomp { gravcomp } else { 0.0 };
            let (a, b) = ((j.range[0] - c) / j.moment, (j.range[1] - c) / j.moment);
            k = k.then(a.min(b), a.max(b));
        }
        let (klo, khi) = match k {
            Clip::Const(force) => return Law::Saturated { force },
            Clip::Range(a, b) => (a, b),
        };
        let y_mid = gain * (0.5 * (cl + ch)) + bias;
        if gain == 0.0 {
            return Law::Saturated {
                force: y_mid.clamp(klo, khi),
            };
        }
        let (a, b) = ((klo - bias) / gain, (khi - bias) / gain);
        let (lo, hi) = (cl.max(a.min(b)), ch.min(a.max(b)));
        if lo < hi {
            Law::Affine { gain, bias, lo, hi }
        } else {
            // No interior: over the whole ctrlrange y is beyond one end of K (or
            // touches it at one control), so the force is that end.
            Law::Saturated {
                force: y_mid.clamp(klo, khi),
            }
        }
    }
}

/// Whether `dof` is one of the dofs that move `body` (its own and its ancestors').
fn moves(model: &MjModel, mut body: usize, dof: usize) -> bool {
    let (parent, adr, num) = (
        model.body_parentid(),
        model.body_dofadr(),
        model.body_dofnum(),
    );
    while body != 0 {
        let (a, n) = (adr[body], num[body]);
        if a >= 0 && (a as usize..(a + n) as usize).contains(&dof) {
            return true;
        }
        body = parent[body].max(0) as usize;
    }
    false
}

/// Whether actuator `a`, whose transmission is not a joint, can have a moment on
/// `dof` (conservatively: any dof that moves a site, body or wrap object it uses).
fn reaches(model: &MjModel, a: usize, dof: usize) -> bool {
    let [id0, id1] = model.actuator_trnid()[a];
    let site = |s: i32| s >= 0 && moves(model, model.site_bodyid()[s as usize] as usize, dof);
    match model.actuator_trntype()[a] {
        MjtTrn::mjTRN_SITE | MjtTrn::mjTRN_SLIDERCRANK => site(id0) || site(id1),
        MjtTrn::mjTRN_TENDON => {
            let t = id0 as usize;
            let adr = model.tendon_adr()[t] as usize;
            let num = model.tendon_num()[t] as usize;
            (adr..adr + num).any(|w| {
                let obj = model.wrap_objid()[w];
                match model.wrap_type()[w] {
                    MjtWrap::mjWRAP_JOINT => {
                        obj >= 0 && model.jnt_dofadr()[obj as usize] as usize == dof
                    }
                    MjtWrap::mjWRAP_SITE => site(obj),
                    MjtWrap::mjWRAP_SPHERE | MjtWrap::mjWRAP_CYLINDER => {
                        obj >= 0 && moves(model, model.geom_bodyid()[obj as usize] as usize, dof)
                    }
                    _ => false,
                }
            })
        }
        // A body transmission (adhesion) pushes through contacts anywhere.
        _ => true,
    }
}

fn is_joint_trn(t: MjtTrn) -> bool {
    matches!(t, MjtTrn::mjTRN_JOINT | MjtTrn::mjTRN_JOINTINPARENT)
}

/// Attaches every force limit to its input (`inputs[a]` is actuator `a`), and returns
/// the limited joints no actuator drives. `forcerange` is attached always; a joint's
/// or tendon's `actuatorfrcrange` only when exactly one actuator drives it (through a
/// joint transmission, for a joint), else [`MjcfError::SharedForceLimit`].
pub(super) fn attach(
    model: &MjModel,
    source_name: &str,
    inputs: &mut [Input],
    gravity_on: bool,
) -> Result<Vec<UndrivenClip>, MjcfError> {
    let nact = inputs.len();
    let actuator = |a: usize| name_of(model, MjtObjBase::mjOBJ_ACTUATOR, a);
    let shared =
        |element, kind, id: usize, drivers: &[usize], reason| MjcfError::SharedForceLimit {
            source_name: source_name.to_string(),
            element,
            name: name_of(model, kind, id),
            actuators: drivers.iter().map(|&a| actuator(a)).collect(),
            reason,
        };
    for (a, input) in inputs.iter_mut().enumerate() {
        if model.actuator_forcelimited()[a] {
            input.clip.force = Some(model.actuator_forcerange()[a]);
        }
    }
    for t in 0..model.ntendon() as usize {
        if !model.tendon_actfrclimited()[t] {
            continue;
        }
        let drivers: Vec<usize> = (0..nact)
            .filter(|&a| {
                model.actuator_trntype()[a] == MjtTrn::mjTRN_TENDON
                    && model.actuator_trnid()[a][0] as usize == t
            })
            .collect();
        let range = model.tendon_actfrcrange()[t];
        match drivers[..] {
            [] => {}
            [a] if range[0] <= 0.0 && 0.0 <= range[1] => inputs[a].clip.tendon = Some(range),
            [_] => {
                return Err(shared(
                    "tendon",
                    MjtObjBase::mjOBJ_TENDON,
                    t,
                    &drivers,
                    "has a range without 0, which MuJoCo does not apply to a zero force",
                ))
            }
            _ => {
                return Err(shared(
                    "tendon",
                    MjtObjBase::mjOBJ_TENDON,
                    t,
                    &drivers,
                    "clips the sum of several actuators' forces",
                ))
            }
        }
    }
    let mut undriven = Vec::new();
    for j in 0..model.njnt() as usize {
        if !model.jnt_actfrclimited()[j] {
            continue;
        }
        if matches!(
            model.jnt_type()[j],
            MjtJoint::mjJNT_FREE | MjtJoint::mjJNT_BALL
        ) {
            return Err(shared(
                "joint",
                MjtObjBase::mjOBJ_JOINT,
                j,
                &[],
                "is a free or ball joint, whose limit clips each of its dofs apart",
            ));
        }
        let dof = model.jnt_dofadr()[j] as usize;
        let range = model.jnt_actfrcrange()[j];
        let gear = |a: usize| model.actuator_gear()[model.actuator_outadr()[a] as usize][0];
        let (mut direct, mut other) = (Vec::new(), Vec::new());
        for a in 0..nact {
            let trn = model.actuator_trntype()[a];
            if is_joint_trn(trn) {
                if model.actuator_trnid()[a][0] as usize == j && gear(a) != 0.0 {
                    direct.push(a);
                }
            } else if reaches(model, a, dof) {
                other.push(a);
            }
        }
        if !other.is_empty() {
            other.extend(direct);
            return Err(shared(
                "joint",
                MjtObjBase::mjOBJ_JOINT,
                j,
                &other,
                "clips one component of the generalised force of an actuator that moves it through a tendon or site",
            ));
        }
        match direct[..] {
            [] => undriven.push(UndrivenClip { dof, range }),
            [a] => {
                inputs[a].clip.joint = Some(JointClip {
                    dof,
                    range,
                    moment: gear(a),
                    gravcomp: gravity_on && model.jnt_actgravcomp()[j],
                })
            }
            _ => {
                return Err(shared(
                    "joint",
                    MjtObjBase::mjOBJ_JOINT,
                    j,
                    &direct,
                    "clips the sum of several actuators' forces",
                ))
            }
        }
    }
    Ok(undriven)
}
