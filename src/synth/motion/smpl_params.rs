//! Writer of Animatable Gaussians' `smpl_params.npz` layout (research note
//! `anchor-avatars-formats.md` §1c), the inverse of [`crate::body::load_smpl_params`], and the
//! mapping of such a (55-joint SMPL-X) sequence back onto a named skeleton.
//!
//! Keys written: `betas (1, nβ)`, `global_orient (N, 3)`, `transl (N, 3)`, `body_pose (N, 63)`,
//! `jaw_pose`, `leye_pose`, `reye_pose (N, 3)`, `left_hand_pose`, `right_hand_pose (N, 45)`
//! (flat-hand axis-angle) and `expression (N, nψ)` when nψ > 0; float32.
//!
//! A 55-joint (SMPL-X) sequence is written as is. Any other skeleton (the shipped `cmu_mb`
//! bodies) is mapped joint by joint through the [`Role`] names: SMPL-X body joint k takes the
//! rotation of the model joint with the same role. Model joints without an SMPL-X counterpart
//! (`LHipJoint`, `Neck1`, thumbs, fingers) must then be at rest in every frame — the layout
//! cannot hold them, and the writer refuses rather than drop them silently.

use super::rig::{Role, Skeleton};
use crate::body::{BodyModel, BodySequence, JointLayout};
use crate::io::npz::NpzOut;
use crate::{Error, Result};
use ndarray::{Array2, Array3, s};
use std::path::Path;

/// Joints of the SMPL-X layout.
const SMPLX_JOINTS: usize = 55;

/// The sequence's rotations in SMPL-X joint order, (N, 54, 3) without the root.
fn smplx_joint_pose(model: &BodyModel, seq: &BodySequence) -> Result<Array3<f32>> {
    let t = seq.frame_count();
    if seq.joint_count() == SMPLX_JOINTS && model.joint_count() == SMPLX_JOINTS {
        return Ok(seq.joint_pose().clone());
    }
    if seq.joint_count() != model.joint_count() {
        return Err(Error::invalid(
            "smpl_params export",
            format!(
                "{}: {} joints, the model has {}",
                seq.source().display(),
                seq.joint_count(),
                model.joint_count()
            ),
        ));
    }
    let skel = Skeleton::resolve(model)?;
    let jp = seq.joint_pose();
    let mut mapped = vec![false; model.joint_count()];
    mapped[0] = true;
    let mut out = Array3::<f32>::zeros((t, SMPLX_JOINTS - 1, 3));
    for role in Role::ALL.into_iter().skip(1) {
        let j = skel.joint(role);
        mapped[j] = true;
        out.slice_mut(s![.., role.smplx_index() - 1, ..])
            .assign(&jp.slice(s![.., j - 1, ..]));
    }
    for (j, _) in mapped.iter().enumerate().filter(|(_, m)| !**m) {
        if let Some(frame) = (0..t).find(|&f| (0..3).any(|c| jp[[f, j - 1, c]] != 0.0)) {
            return Err(Error::invalid(
                "smpl_params export",
                format!(
                    "{}: joint `{}` is rotated in frame {frame} but has no SMPL-X counterpart; \
                     the smpl_params layout cannot store it (use the pica motion .npz)",
                    seq.source().display(),
                    model.joint_names[j]
                ),
            ));
        }
    }
    Ok(out)
}

/// Writes `seq` (a motion for `model`) in the `smpl_params.npz` layout (see the module docs).
pub fn write_smpl_params(
    path: impl AsRef<Path>,
    model: &BodyModel,
    seq: &BodySequence,
) -> Result<()> {
    let path = path.as_ref();
    let jp = smplx_joint_pose(model, seq)?;
    let t = seq.frame_count();
    let flat = |first: usize, count: usize| -> Array2<f32> {
        jp.slice(s![.., first - 1..first - 1 + count, ..])
            .to_owned()
            .into_shape_with_order((t, 3 * count))
            .expect("contiguous")
    };
    let mut out = NpzOut::create(path)?;
    let betas =
        Array2::from_shape_vec((1, seq.betas().len()), seq.betas().to_vec()).expect("one row");
    out.add("betas", &betas)?;
    out.add("global_orient", seq.global_orient())?;
    out.add("transl", seq.transl())?;
    out.add("body_pose", &flat(1, 21))?;
    out.add("jaw_pose", &flat(22, 1))?;
    out.add("leye_pose", &flat(23, 1))?;
    out.add("reye_pose", &flat(24, 1))?;
    out.add("left_hand_pose", &flat(25, 15))?;
    out.add("right_hand_pose", &flat(40, 15))?;
    if seq.expression().ncols() > 0 {
        out.add("expression", seq.expression())?;
    }
    out.finish()?;
    Ok(())
}

/// A 55-joint SMPL-X sequence (as [`crate::body::load_smpl_params`] returns) expressed on
/// `model`'s skeleton: a 55-joint model takes it as is ([`BodySequence::for_model`]), a named
/// skeleton gets each role's rotation and rest elsewhere (jaw, eyes and hands are dropped).
pub fn smplx_to_model(seq: &BodySequence, model: &BodyModel) -> Result<BodySequence> {
    if seq.layout() != JointLayout::SmplX {
        return Err(Error::format(
            seq.source(),
            "pose",
            format!(
                "an SMPL-X sequence of {SMPLX_JOINTS} joints, found {}",
                seq.joint_count()
            ),
        ));
    }
    if model.joint_count() == SMPLX_JOINTS {
        return seq.for_model(model);
    }
    let skel = Skeleton::resolve(model)?;
    let t = seq.frame_count();
    let src = seq.joint_pose();
    let mut jp = Array3::<f32>::zeros((t, model.joint_count() - 1, 3));
    for role in Role::ALL.into_iter().skip(1) {
        jp.slice_mut(s![.., skel.joint(role) - 1, ..])
            .assign(&src.slice(s![.., role.smplx_index() - 1, ..]));
    }
    let fitted = BodySequence::new(
        seq.source(),
        seq.fps(),
        seq.betas().to_vec(),
        seq.global_orient().clone(),
        jp,
        seq.expression().clone(),
        seq.transl().clone(),
    )?;
    fitted.for_model(model)
}
