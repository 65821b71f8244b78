//! One entry point for "a file of body parameters": detects the layout from the array names.

use super::amass::{AmassMotion, TARGET_FPS};
use super::model::BodyModel;
use super::params::{BodySequence, JointLayout};
use super::retarget::{Retarget, SMPL_PELVIS};
use super::rotation::z_up_to_y_up;
use super::smpl_params::load_smpl_params;
use crate::io::npz::NpzArchive;
use crate::{Error, Result};
use std::path::Path;

/// The parameter-file layouts pica reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MotionFormat {
    /// AMASS (`poses`, `trans`, ...), Z-up, resampled to 30 fps on load.
    Amass,
    /// Animatable Gaussians' `smpl_params.npz` (`global_orient`, `body_pose`, ...), Y-up.
    SmplParams,
    /// pica's own motion file (`joint_pose`, any joint tree; [`BodySequence::save_npz`]).
    Pica,
}

/// Which layout `path` holds.
pub fn detect_format(path: &Path) -> Result<MotionFormat> {
    let npz = NpzArchive::open(path)?;
    if npz.has("joint_pose") {
        Ok(MotionFormat::Pica)
    } else if npz.has("poses") {
        Ok(MotionFormat::Amass)
    } else if npz.has("body_pose") || npz.has("global_orient") {
        Ok(MotionFormat::SmplParams)
    } else {
        Err(Error::format(
            path,
            "archive",
            format!(
                "AMASS arrays (poses, trans, mocap_framerate), smpl_params arrays \
                 (global_orient, body_pose, transl, betas) or pica motion arrays \
                 (global_orient, joint_pose, transl); found: {}",
                npz.names().join(", ")
            ),
        ))
    }
}

/// The retargeting to use when an SMPL-family motion meets a model with another skeleton
/// (not SMPL-H/SMPL-X sized) whose joint names match SMPL body joints.
fn retarget_for(seq: &BodySequence, model: &BodyModel) -> Option<Retarget> {
    let smpl_motion = matches!(seq.layout(), JointLayout::SmplH | JointLayout::SmplX);
    let smpl_model = matches!(model.joint_count(), 52 | 55);
    if !smpl_motion || smpl_model || seq.joint_count() == model.joint_count() {
        return None;
    }
    Retarget::to_model(model).ok()
}

/// Loads body parameters for `model` from an AMASS file (→ Y-up, 30 fps), an
/// Animatable-Gaussians `smpl_params.npz` or a pica motion file, adapted to the model's joints
/// and shape spaces. SMPL-family motions are retargeted ([`Retarget`]) onto models with another
/// skeleton whose joint names are known (the shipped MakeHuman CMU-MB bodies); a retargeted
/// AMASS motion is also stood on the target's floor ([`Retarget::ground`]: AMASS heights are
/// the SMPL body's, a fit's `smpl_params.npz` is kept as it is).
pub fn load_motion(path: impl AsRef<Path>, model: &BodyModel) -> Result<BodySequence> {
    let path = path.as_ref();
    match detect_format(path)? {
        MotionFormat::Amass => {
            let motion = AmassMotion::load(path)?;
            match retarget_for(&motion.raw, model) {
                // Retargeted, then stood on the target's floor (`Retarget::ground`).
                Some(r) => r
                    .ground(
                        &r.apply(
                            &motion
                                .raw
                                .resample(TARGET_FPS)?
                                .rotate_world_about(z_up_to_y_up(), SMPL_PELVIS)?,
                        )?,
                    )?
                    .for_model(model),
                None => motion.to_sequence(model, TARGET_FPS),
            }
        }
        MotionFormat::SmplParams => {
            let seq = load_smpl_params(path)?;
            match retarget_for(&seq, model) {
                Some(r) => r.apply(&seq)?.for_model(model),
                None => seq.for_model(model),
            }
        }
        MotionFormat::Pica => BodySequence::load_npz(path)?.for_model(model),
    }
}
