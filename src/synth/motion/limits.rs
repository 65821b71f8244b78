//! Human-plausible joint ranges, and a check that a motion stays inside them.
//!
//! Hinge joints (knees, elbows, ankles) may rotate only about their anatomical axis, in one
//! direction (knees bend backwards, elbows forwards); the others are limited to a cone of
//! rotation angle `‖θ‖`. Ranges follow common range-of-motion tables (knee 0–150°, elbow
//! 0–150°, ankle 45° plantar to 40° dorsal flexion, hip ≤ 120°, each spine joint ≤ 30°).

use super::rig::{Role, Skeleton};
use crate::body::{BodyModel, BodySequence};
use crate::{Error, Result};
use glam::DVec3;

/// How a joint may rotate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Limit {
    /// Only about the axis that swings the bone towards `target`, angle in `[min, max]` rad.
    /// With `sagittal`, the axis lies in the body's sagittal plane
    /// ([`Skeleton::sagittal_axis`]); otherwise it is [`Skeleton::swing_axis`].
    Hinge {
        target: DVec3,
        sagittal: bool,
        min: f64,
        max: f64,
    },
    /// Any axis, `‖θ‖ ≤ max` rad.
    Cone { max: f64 },
}

/// Largest off-axis rotation a hinge tolerates (rad).
pub const HINGE_OFF_AXIS: f64 = 1e-3;

const KNEE: Limit = Limit::Hinge {
    target: DVec3::NEG_Z,
    sagittal: true,
    min: 0.0,
    max: 2.62,
};
const ELBOW: Limit = Limit::Hinge {
    target: DVec3::Z,
    sagittal: false,
    min: 0.0,
    max: 2.62,
};
const ANKLE: Limit = Limit::Hinge {
    target: DVec3::Y,
    sagittal: true,
    min: -0.79,
    max: 0.70,
};

/// The limits of every driven role (the root is free).
pub const JOINT_LIMITS: [(Role, Limit); 21] = [
    (Role::LeftHip, Limit::Cone { max: 2.1 }),
    (Role::RightHip, Limit::Cone { max: 2.1 }),
    (Role::Spine1, Limit::Cone { max: 0.52 }),
    (Role::LeftKnee, KNEE),
    (Role::RightKnee, KNEE),
    (Role::Spine2, Limit::Cone { max: 0.52 }),
    (Role::LeftAnkle, ANKLE),
    (Role::RightAnkle, ANKLE),
    (Role::Spine3, Limit::Cone { max: 0.52 }),
    (Role::LeftFoot, Limit::Cone { max: 0.6 }),
    (Role::RightFoot, Limit::Cone { max: 0.6 }),
    (Role::Neck, Limit::Cone { max: 0.7 }),
    (Role::LeftCollar, Limit::Cone { max: 0.4 }),
    (Role::RightCollar, Limit::Cone { max: 0.4 }),
    (Role::Head, Limit::Cone { max: 0.7 }),
    (Role::LeftShoulder, Limit::Cone { max: 1.6 }),
    (Role::RightShoulder, Limit::Cone { max: 1.6 }),
    (Role::LeftElbow, ELBOW),
    (Role::RightElbow, ELBOW),
    (Role::LeftWrist, Limit::Cone { max: 1.2 }),
    (Role::RightWrist, Limit::Cone { max: 1.2 }),
];

/// Checks every frame of `seq` (a sequence for `model`) against [`JOINT_LIMITS`]; the error
/// names the frame, joint, angle and range.
pub fn check_joint_limits(model: &BodyModel, seq: &BodySequence) -> Result<()> {
    let skel = Skeleton::resolve(model)?;
    if seq.joint_count() != skel.joint_count() {
        return Err(Error::invalid(
            "motion",
            format!(
                "{} joints, the model has {}",
                seq.joint_count(),
                skel.joint_count()
            ),
        ));
    }
    let jp = seq.joint_pose();
    for t in 0..seq.frame_count() {
        for (role, limit) in JOINT_LIMITS {
            let j = skel.joint(role);
            let aa = DVec3::new(
                jp[[t, j - 1, 0]] as f64,
                jp[[t, j - 1, 1]] as f64,
                jp[[t, j - 1, 2]] as f64,
            );
            let fail = |why: String| {
                Err(Error::invalid(
                    "joint limits",
                    format!(
                        "{}: frame {t}, joint `{}`: {why}",
                        seq.source().display(),
                        model.joint_names[j]
                    ),
                ))
            };
            match limit {
                Limit::Cone { max } => {
                    if aa.length() > max {
                        return fail(format!("rotation {:.3} rad > {max} rad", aa.length()));
                    }
                }
                Limit::Hinge {
                    target,
                    sagittal,
                    min,
                    max,
                } => {
                    let axis = if sagittal {
                        skel.sagittal_axis(role, target)
                    } else {
                        skel.swing_axis(role, target)
                    };
                    let angle = aa.dot(axis);
                    let off = (aa - angle * axis).length();
                    if off > HINGE_OFF_AXIS {
                        return fail(format!(
                            "{off:.4} rad of rotation off the hinge axis {axis:?}"
                        ));
                    }
                    if !(min..=max).contains(&angle) {
                        return fail(format!("hinge angle {angle:.3} rad outside [{min}, {max}]"));
                    }
                }
            }
        }
    }
    Ok(())
}
