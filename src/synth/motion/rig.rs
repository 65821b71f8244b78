//! The joints a procedural motion drives, looked up by name on a [`BodyModel`].
//!
//! Each [`Role`] is one of the 22 SMPL-X body joints (in SMPL-X order) and knows its name in
//! the MakeHuman `cmu_mb` rig shipped with pica and in SMPL-X, so the same motion drives either
//! skeleton. Rotation axes are not assumed: a hinge axis is computed from the rest bone
//! direction and the direction the child should move (`axis = bone × target`, so a positive
//! rotation about it swings the bone towards `target`).

use crate::body::BodyModel;
use crate::{Error, Result};
use glam::DVec3;

/// One body joint by anatomical role, in SMPL-X body order (`pelvis` = 0 … `right_wrist` = 21).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Role {
    Pelvis,
    LeftHip,
    RightHip,
    Spine1,
    LeftKnee,
    RightKnee,
    Spine2,
    LeftAnkle,
    RightAnkle,
    Spine3,
    LeftFoot,
    RightFoot,
    Neck,
    LeftCollar,
    RightCollar,
    Head,
    LeftShoulder,
    RightShoulder,
    LeftElbow,
    RightElbow,
    LeftWrist,
    RightWrist,
}

impl Role {
    /// All roles in SMPL-X body order.
    pub const ALL: [Role; 22] = [
        Role::Pelvis,
        Role::LeftHip,
        Role::RightHip,
        Role::Spine1,
        Role::LeftKnee,
        Role::RightKnee,
        Role::Spine2,
        Role::LeftAnkle,
        Role::RightAnkle,
        Role::Spine3,
        Role::LeftFoot,
        Role::RightFoot,
        Role::Neck,
        Role::LeftCollar,
        Role::RightCollar,
        Role::Head,
        Role::LeftShoulder,
        Role::RightShoulder,
        Role::LeftElbow,
        Role::RightElbow,
        Role::LeftWrist,
        Role::RightWrist,
    ];

    /// Index in the SMPL-X joint order (root = 0, body joints 1..=21).
    pub fn smplx_index(self) -> usize {
        Role::ALL.iter().position(|&r| r == self).expect("listed")
    }

    /// SMPL-X joint name.
    pub fn smplx_name(self) -> &'static str {
        use Role::*;
        match self {
            Pelvis => "pelvis",
            LeftHip => "left_hip",
            RightHip => "right_hip",
            Spine1 => "spine1",
            LeftKnee => "left_knee",
            RightKnee => "right_knee",
            Spine2 => "spine2",
            LeftAnkle => "left_ankle",
            RightAnkle => "right_ankle",
            Spine3 => "spine3",
            LeftFoot => "left_foot",
            RightFoot => "right_foot",
            Neck => "neck",
            LeftCollar => "left_collar",
            RightCollar => "right_collar",
            Head => "head",
            LeftShoulder => "left_shoulder",
            RightShoulder => "right_shoulder",
            LeftElbow => "left_elbow",
            RightElbow => "right_elbow",
            LeftWrist => "left_wrist",
            RightWrist => "right_wrist",
        }
    }

    /// Name of the same joint in MakeHuman's `cmu_mb` rig (bone heads; `LeftUpLeg`'s head is
    /// the hip joint, `LeftLeg`'s the knee, and so on).
    pub fn cmu_name(self) -> &'static str {
        use Role::*;
        match self {
            Pelvis => "Hips",
            LeftHip => "LeftUpLeg",
            RightHip => "RightUpLeg",
            Spine1 => "LowerBack",
            LeftKnee => "LeftLeg",
            RightKnee => "RightLeg",
            Spine2 => "Spine",
            LeftAnkle => "LeftFoot",
            RightAnkle => "RightFoot",
            Spine3 => "Spine1",
            LeftFoot => "LeftToeBase",
            RightFoot => "RightToeBase",
            Neck => "Neck",
            LeftCollar => "LeftShoulder",
            RightCollar => "RightShoulder",
            Head => "Head",
            LeftShoulder => "LeftArm",
            RightShoulder => "RightArm",
            LeftElbow => "LeftForeArm",
            RightElbow => "RightForeArm",
            LeftWrist => "LeftHand",
            RightWrist => "RightHand",
        }
    }

    /// The joint this role's bone points to at rest (its anatomical child), if any.
    pub fn child(self) -> Option<Role> {
        use Role::*;
        Some(match self {
            Pelvis => Spine1,
            LeftHip => LeftKnee,
            RightHip => RightKnee,
            LeftKnee => LeftAnkle,
            RightKnee => RightAnkle,
            LeftAnkle => LeftFoot,
            RightAnkle => RightFoot,
            Spine1 => Spine2,
            Spine2 => Spine3,
            Spine3 => Neck,
            Neck => Head,
            LeftCollar => LeftShoulder,
            RightCollar => RightShoulder,
            LeftShoulder => LeftElbow,
            RightShoulder => RightElbow,
            LeftElbow => LeftWrist,
            RightElbow => RightWrist,
            LeftFoot | RightFoot | Head | LeftWrist | RightWrist => return None,
        })
    }

    /// The mirrored role (left ↔ right; central joints map to themselves).
    pub fn mirror(self) -> Role {
        use Role::*;
        match self {
            LeftHip => RightHip,
            RightHip => LeftHip,
            LeftKnee => RightKnee,
            RightKnee => LeftKnee,
            LeftAnkle => RightAnkle,
            RightAnkle => LeftAnkle,
            LeftFoot => RightFoot,
            RightFoot => LeftFoot,
            LeftCollar => RightCollar,
            RightCollar => LeftCollar,
            LeftShoulder => RightShoulder,
            RightShoulder => LeftShoulder,
            LeftElbow => RightElbow,
            RightElbow => LeftElbow,
            LeftWrist => RightWrist,
            RightWrist => LeftWrist,
            r => r,
        }
    }
}

/// A model's skeleton resolved for procedural motion: joint index per role and rest joints.
#[derive(Debug, Clone)]
pub struct Skeleton {
    index: [usize; 22],
    /// Rest joints of the template (zero shape), metres, Y up.
    pub rest_joints: Vec<DVec3>,
    /// Parent of each model joint (−1 for the root).
    pub parents: Vec<i32>,
}

impl Skeleton {
    /// Looks every [`Role`] up by name (`cmu_mb` name first, then SMPL-X name). A model without
    /// joint names, or lacking one, is an error naming the joint and the names it has.
    pub fn resolve(model: &BodyModel) -> Result<Self> {
        if model.joint_names.is_empty() {
            return Err(Error::invalid(
                "body model joints",
                "the model has no joint names (`joint_names`); procedural motions look joints up \
                 by name (MakeHuman cmu_mb or SMPL-X names)",
            ));
        }
        let mut index = [0usize; 22];
        for role in Role::ALL {
            let found = model
                .joint_names
                .iter()
                .position(|n| n == role.cmu_name() || n == role.smplx_name());
            match found {
                Some(i) => index[role.smplx_index()] = i,
                None => {
                    return Err(Error::invalid(
                        "body model joints",
                        format!(
                            "no joint named `{}` (cmu_mb) or `{}` (SMPL-X); the model has: {}",
                            role.cmu_name(),
                            role.smplx_name(),
                            model.joint_names.join(", ")
                        ),
                    ));
                }
            }
        }
        if index[Role::Pelvis.smplx_index()] != 0 {
            return Err(Error::invalid(
                "body model joints",
                format!(
                    "the pelvis (`{}` / `{}`) must be the root joint 0, found at {}",
                    Role::Pelvis.cmu_name(),
                    Role::Pelvis.smplx_name(),
                    index[0]
                ),
            ));
        }
        let rest = model.rest_joints();
        let rest_joints = rest
            .rows()
            .into_iter()
            .map(|r| DVec3::new(r[0] as f64, r[1] as f64, r[2] as f64))
            .collect();
        Ok(Skeleton {
            index,
            rest_joints,
            parents: model.parents.clone(),
        })
    }

    /// Model joint index of `role`.
    pub fn joint(&self, role: Role) -> usize {
        self.index[role.smplx_index()]
    }

    pub fn joint_count(&self) -> usize {
        self.parents.len()
    }

    /// Rest position of `role`'s joint.
    pub fn rest(&self, role: Role) -> DVec3 {
        self.rest_joints[self.joint(role)]
    }

    /// Unit rest direction of `role`'s bone (towards its child joint).
    pub fn bone(&self, role: Role) -> DVec3 {
        let child = role.child().unwrap_or(role);
        (self.rest(child) - self.rest(role)).normalize_or_zero()
    }

    /// Unit hinge axis that swings `role`'s bone towards `target`: `bone × target`, normalised.
    /// A positive angle about it moves the child joint towards `target`.
    pub fn swing_axis(&self, role: Role, target: DVec3) -> DVec3 {
        let axis = self.bone(role).cross(target.normalize());
        if axis.length() < 1e-6 {
            // Bone parallel to the target: any perpendicular axis; pick the one closest to X.
            DVec3::X
        } else {
            axis.normalize()
        }
    }

    /// Hinge axis in the body's sagittal (Y–Z) plane: like [`Skeleton::swing_axis`] with the
    /// bone's sideways (X) component removed first, so the axis is ±X for a bone in or near
    /// that plane. Leg joints use it: flexing about X keeps every leg joint's sideways position,
    /// so an abducted rest leg does not swing its foot inwards.
    pub fn sagittal_axis(&self, role: Role, target: DVec3) -> DVec3 {
        let b = self.bone(role);
        let axis = DVec3::new(0.0, b.y, b.z).cross(DVec3::new(0.0, target.y, target.z));
        if axis.length() < 1e-6 {
            DVec3::X
        } else {
            axis.normalize()
        }
    }

    /// Rest hip-to-ankle length (mean of both legs), metres.
    pub fn leg_length(&self) -> f64 {
        0.5 * ((self.rest(Role::LeftAnkle) - self.rest(Role::LeftHip)).length()
            + (self.rest(Role::RightAnkle) - self.rest(Role::RightHip)).length())
    }
}
