//! Retargeting SMPL-family motions (SMPL-H / SMPL-X body joints 0..21: AMASS, Animatable
//! Gaussians fits) onto a body with another skeleton, matched by joint name — the shipped
//! MakeHuman bodies use the 31-joint CMU-MB rig.
//!
//! Method (bone-direction transfer, host f64): let `Q_s` be the world rotation of source joint
//! s (product of its chain's local rotations; SMPL rest frames are the identity, the rest pose
//! a T-pose) and `b_s` the direction of its bone in the SMPL T-pose. A target joint k mapped to
//! s gets the world rotation `Q'_k = Q_s · C_k`, where `C_k` is the shortest rotation taking the
//! target's rest bone direction `d_k` (joint → mean of its children) onto `b_s`; so posed target
//! bones point where the source bones point (`Q'_k d̂_k = Q_s b̂_s`). Unmapped target joints, and
//! bones too short to give a direction, keep their parent's alignment. Local rotations are
//! `R'_k = Q'_parent⁻¹ Q'_k`.
//!
//! The root follows the source pelvis: `transl' = transl + J0_src − J0_target`, with `J0_src` an
//! approximate SMPL-family pelvis ([`SMPL_PELVIS`]); the source model itself is not at hand
//! (it is licence-restricted), so the root path can be offset by a few centimetres and the feet
//! of a body with shorter legs hover by the leg-length difference.

use super::model::BodyModel;
use super::params::BodySequence;
use super::rotation::{axis_angle_to_quat, quat_to_axis_angle};
use crate::{Error, Result};
use glam::{DQuat, DVec3};
use ndarray::{Array2, Array3};

/// Parents of the 22 SMPL body joints (shared by SMPL-H and SMPL-X).
pub const SMPL_BODY_PARENTS: [i32; 22] = [
    -1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19,
];

/// Approximate rest pelvis (joint 0) of the neutral SMPL-family bodies, metres, Y up.
pub const SMPL_PELVIS: [f64; 3] = [0.0, -0.3, 0.02];

/// Rest (T-pose) bone direction of SMPL body joint s (towards its main child), Y up, +x the
/// subject's left, +z forward; `None` for the pelvis (several children, no alignment).
fn smpl_bone_direction(s: usize) -> Option<DVec3> {
    let l = |x: f64, y: f64, z: f64| Some(DVec3::new(x, y, z).normalize());
    match s {
        1 => l(0.08, -1.0, 0.02),
        2 => l(-0.08, -1.0, 0.02),
        4 => l(-0.05, -1.0, -0.1),
        5 => l(0.05, -1.0, -0.1),
        7 => l(0.3, -0.37, 0.88),
        8 => l(-0.3, -0.37, 0.88),
        10 | 11 => l(0.0, 0.0, 1.0),
        3 | 6 | 9 | 15 => l(0.0, 1.0, 0.0),
        12 => l(0.0, 1.0, 0.1),
        13 => l(1.0, 0.3, 0.0),
        14 => l(-1.0, 0.3, 0.0),
        16 | 18 | 20 => l(1.0, 0.0, 0.0),
        17 | 19 | 21 => l(-1.0, 0.0, 0.0),
        _ => None,
    }
}

/// Target joint name → SMPL body joint, for the CMU-MB rig (MakeHuman `cmu_mb`) and for
/// skeletons that use the SMPL joint names.
fn smpl_joint_for(name: &str) -> Option<usize> {
    let s = match name {
        "Hips" | "pelvis" => 0,
        "LeftUpLeg" | "left_hip" => 1,
        "RightUpLeg" | "right_hip" => 2,
        "LowerBack" | "spine1" => 3,
        "LeftLeg" | "left_knee" => 4,
        "RightLeg" | "right_knee" => 5,
        "Spine" | "spine2" => 6,
        "LeftFoot" | "left_ankle" => 7,
        "RightFoot" | "right_ankle" => 8,
        "Spine1" | "spine3" => 9,
        "LeftToeBase" | "left_foot" => 10,
        "RightToeBase" | "right_foot" => 11,
        "Neck" | "neck" => 12,
        "LeftShoulder" | "left_collar" => 13,
        "RightShoulder" | "right_collar" => 14,
        "Head" | "head" => 15,
        "LeftArm" | "left_shoulder" => 16,
        "RightArm" | "right_shoulder" => 17,
        "LeftForeArm" | "left_elbow" => 18,
        "RightForeArm" | "right_elbow" => 19,
        "LeftHand" | "left_wrist" => 20,
        "RightHand" | "right_wrist" => 21,
        _ => return None,
    };
    Some(s)
}

/// Bones shorter than this (metres) give no reliable direction and keep the parent's alignment.
const MIN_BONE: f64 = 0.04;

/// A precomputed SMPL-body → target-skeleton mapping.
#[derive(Debug, Clone)]
pub struct Retarget {
    parents: Vec<i32>,
    /// SMPL body joint driving each target joint.
    source: Vec<Option<usize>>,
    /// Rest alignment `C_k` of each target joint.
    align: Vec<DQuat>,
    /// Target rest pelvis (joint 0).
    root: DVec3,
    /// Target rest joints.
    rest: Vec<DVec3>,
}

impl Retarget {
    /// Builds the mapping for `model` from its joint names; an error when the model has no
    /// names, or its root is not a pelvis, or fewer than 12 joints can be matched.
    pub fn to_model(model: &BodyModel) -> Result<Retarget> {
        let j = model.joint_count();
        if model.joint_names.len() != j {
            return Err(Error::invalid(
                "retarget",
                "the target model has no joint names to match SMPL joints against",
            ));
        }
        let source: Vec<Option<usize>> = model
            .joint_names
            .iter()
            .map(|n| smpl_joint_for(n))
            .collect();
        let matched = source.iter().flatten().count();
        if source[0] != Some(0) || matched < 12 {
            return Err(Error::invalid(
                "retarget",
                format!(
                    "only {matched} of the model's {j} joints match SMPL body joints (root '{}')",
                    model.joint_names[0]
                ),
            ));
        }
        let rest = model.rest_joints();
        let pos = |k: usize| {
            DVec3::new(
                rest[[k, 0]] as f64,
                rest[[k, 1]] as f64,
                rest[[k, 2]] as f64,
            )
        };
        let mut align = vec![DQuat::IDENTITY; j];
        for k in 1..j {
            let parent_align = align[model.parents[k] as usize];
            let children: Vec<usize> = (0..j).filter(|&c| model.parents[c] == k as i32).collect();
            let dir = if children.is_empty() {
                None
            } else {
                let mean = children.iter().map(|&c| pos(c)).sum::<DVec3>() / children.len() as f64;
                let d = mean - pos(k);
                (d.length() >= MIN_BONE).then(|| d.normalize())
            };
            align[k] = match (source[k].and_then(smpl_bone_direction), dir) {
                (Some(b), Some(d)) => DQuat::from_rotation_arc(d, b),
                _ => parent_align,
            };
        }
        Ok(Retarget {
            parents: model.parents.clone(),
            source,
            align,
            root: pos(0),
            rest: (0..j).map(pos).collect(),
        })
    }

    /// The motion `seq` (an SMPL-H or SMPL-X sequence, Y up) on the target skeleton: per-joint
    /// rotations by bone-direction transfer, root path by the pelvis; zero shape and expression.
    pub fn apply(&self, seq: &BodySequence) -> Result<BodySequence> {
        if seq.joint_count() < 22 {
            return Err(Error::format(
                seq.source(),
                "pose",
                format!(
                    "an SMPL-family pose (≥ 22 joints) to retarget, found {} joints",
                    seq.joint_count()
                ),
            ));
        }
        let t_n = seq.frame_count();
        let j = self.parents.len();
        let go = seq.global_orient();
        let jp = seq.joint_pose();
        let tr = seq.transl();
        let mut global = Array2::zeros((t_n, 3));
        let mut joints = Array3::zeros((t_n, j - 1, 3));
        let mut transl = Array2::zeros((t_n, 3));
        let pelvis = DVec3::from_array(SMPL_PELVIS);
        for t in 0..t_n {
            // World rotations of the 22 source body joints.
            let mut q_src = [DQuat::IDENTITY; 22];
            for s in 0..22 {
                let aa = if s == 0 {
                    [go[[t, 0]], go[[t, 1]], go[[t, 2]]]
                } else {
                    [jp[[t, s - 1, 0]], jp[[t, s - 1, 1]], jp[[t, s - 1, 2]]]
                };
                let local = axis_angle_to_quat(aa.map(f64::from));
                q_src[s] = match SMPL_BODY_PARENTS[s] {
                    -1 => local,
                    p => q_src[p as usize] * local,
                };
            }
            // World rotations of the target joints, then local ones.
            let mut q_tgt = vec![DQuat::IDENTITY; j];
            for k in 0..j {
                q_tgt[k] = match self.source[k] {
                    Some(s) => (q_src[s] * self.align[k]).normalize(),
                    None => q_tgt[self.parents[k].max(0) as usize],
                };
                let local = if k == 0 {
                    q_tgt[0]
                } else {
                    q_tgt[self.parents[k] as usize].inverse() * q_tgt[k]
                };
                let aa = quat_to_axis_angle(local);
                for c in 0..3 {
                    if k == 0 {
                        global[[t, c]] = aa[c] as f32;
                    } else {
                        joints[[t, k - 1, c]] = aa[c] as f32;
                    }
                }
            }
            let src_t = DVec3::new(tr[[t, 0]] as f64, tr[[t, 1]] as f64, tr[[t, 2]] as f64);
            let new_t = src_t + pelvis - self.root;
            for c in 0..3 {
                transl[[t, c]] = new_t[c] as f32;
            }
        }
        BodySequence::new(
            seq.source(),
            seq.fps(),
            Vec::new(),
            global,
            joints,
            Array2::zeros((t_n, 0)),
            transl,
        )
    }

    /// `seq` (a motion on the target skeleton, e.g. from [`Self::apply`]) moved up or down by one
    /// constant so that its lowest foot joint over the whole sequence (the joints driven by the
    /// SMPL ankles and feet) is at the lowest rest height of those joints: the target stands on
    /// its own floor at the frame where a foot is lowest. [`Self::apply`]'s root path follows an
    /// approximate SMPL pelvis, so a target with other leg lengths would otherwise hover or sink
    /// by the difference (8.5 cm for the shipped MakeHuman body under the smplx repository's
    /// AMASS sample). Assumes a foot touches the floor at some frame (locomotion, standing); the
    /// rotations and the horizontal path are kept. Forward kinematics on the host (f64) with the
    /// rest skeleton (shape offsets not included).
    pub fn ground(&self, seq: &BodySequence) -> Result<BodySequence> {
        let j = self.parents.len();
        if seq.joint_count() != j {
            return Err(Error::format(
                seq.source(),
                "pose",
                format!(
                    "a motion on the target's {j} joints to ground, found {}",
                    seq.joint_count()
                ),
            ));
        }
        let feet: Vec<usize> = (0..j)
            .filter(|&k| matches!(self.source[k], Some(7 | 8 | 10 | 11)))
            .collect();
        if feet.is_empty() || seq.frame_count() == 0 {
            return Ok(seq.clone());
        }
        let rest_low = feet
            .iter()
            .map(|&k| self.rest[k].y)
            .fold(f64::INFINITY, f64::min);
        let (go, jp, tr) = (seq.global_orient(), seq.joint_pose(), seq.transl());
        let mut posed_low = f64::INFINITY;
        for t in 0..seq.frame_count() {
            let mut world = vec![DQuat::IDENTITY; j];
            let mut at = vec![DVec3::ZERO; j];
            for k in 0..j {
                let aa = if k == 0 {
                    [go[[t, 0]], go[[t, 1]], go[[t, 2]]]
                } else {
                    [jp[[t, k - 1, 0]], jp[[t, k - 1, 1]], jp[[t, k - 1, 2]]]
                };
                let local = axis_angle_to_quat(aa.map(f64::from));
                match self.parents[k] {
                    p if p < 0 => {
                        world[k] = local;
                        at[k] = self.rest[k]
                            + DVec3::new(tr[[t, 0]] as f64, tr[[t, 1]] as f64, tr[[t, 2]] as f64);
                    }
                    p => {
                        let p = p as usize;
                        world[k] = world[p] * local;
                        at[k] = at[p] + world[p] * (self.rest[k] - self.rest[p]);
                    }
                }
            }
            for &k in &feet {
                posed_low = posed_low.min(at[k].y);
            }
        }
        let lift = (rest_low - posed_low) as f32;
        let mut transl = tr.clone();
        for t in 0..seq.frame_count() {
            transl[[t, 1]] += lift;
        }
        BodySequence::new(
            seq.source(),
            seq.fps(),
            seq.betas().to_vec(),
            go.clone(),
            jp.clone(),
            seq.expression().clone(),
            transl,
        )
    }

    /// The rest bone alignment `C_k` of target joint k (for inspection and tests).
    pub fn alignment(&self, k: usize) -> DQuat {
        self.align[k]
    }

    /// The SMPL body joint that drives target joint k, if any.
    pub fn source_joint(&self, k: usize) -> Option<usize> {
        self.source[k]
    }
}

/// The source bone direction `b_s` used for SMPL joint s (for tests).
pub fn source_bone_direction(s: usize) -> Option<[f64; 3]> {
    smpl_bone_direction(s).map(|d| d.to_array())
}
