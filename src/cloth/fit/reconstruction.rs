//! The reconstructed clothing motion of a trained avatar as the fit's sequence
//! (`pica cloth fit --run`): `p^r_t` is the avatar's clothing mesh posed for training frame `t`
//! by PICA's eq. dfm (LBS of the canonical mesh plus the non-rigid deformer), the body posed
//! from the trained body parameters, the rest state the trained canonical clothing mesh.
//! Pinned: the waistband, every canonical vertex within `pin_top` of the highest (the same
//! rule the synthetic captures simulate with).

use crate::cloth::Material;
use crate::cloth::eval::{BodySequence, EvalSequence};
use crate::geometry::tensor_points;
use crate::train::run::LoadedRun;
use crate::{Error, Result};
use glam::DVec3;

/// The avatar's clothing motion over its training frames.
#[derive(Debug, Clone)]
pub struct ReconstructedMotion {
    pub sequence: EvalSequence,
    /// The capture frame number of each sequence frame (steps are scored only where frames
    /// are consecutive).
    pub frame_numbers: Vec<u32>,
}

fn points(p: &[glam::Vec3]) -> Vec<DVec3> {
    p.iter().map(|v| v.as_dvec3()).collect()
}

/// Poses `run`'s avatar at every training frame. `reference` is recorded as the sequence's
/// material (a synthetic capture's ground truth, for the comparison). Errors for a run
/// without a clothing layer.
pub fn reconstructed_motion(
    run: &LoadedRun,
    pin_top: f64,
    reference: Option<Material>,
) -> Result<ReconstructedMotion> {
    let avatar = &run.avatar;
    let layer = avatar.clothing.as_ref().ok_or_else(|| {
        Error::invalid(
            "run",
            "its avatar has no clothing layer (trained with data.clothing = \"none\"): there is no garment to fit",
        )
    })?;
    let canonical = tensor_points(layer.vertices.val())?;
    let pinned: Vec<u32> = crate::animate::waistband(&canonical, pin_top)
        .into_iter()
        .map(|v| v as u32)
        .collect();
    let rest = points(&canonical);
    let faces = layer.faces().to_vec();
    let mut cloth = Vec::with_capacity(avatar.frame_count());
    let mut body = Vec::with_capacity(avatar.frame_count());
    let mut body_faces = Vec::new();
    for t in 0..avatar.frame_count() {
        let m = avatar.posed_meshes(t)?;
        let c = m
            .clothing
            .ok_or_else(|| Error::invalid("run", "a posed frame without its clothing mesh"))?;
        cloth.push(points(&c.positions));
        body.push(points(&m.body.positions));
        body_faces = m.body.faces;
    }
    let frame_numbers = run.capture.frames().to_vec();
    if frame_numbers.len() != cloth.len() {
        return Err(Error::invalid(
            "run",
            format!(
                "the avatar has {} frames but its capture selection {}",
                cloth.len(),
                frame_numbers.len()
            ),
        ));
    }
    Ok(ReconstructedMotion {
        sequence: EvalSequence {
            rest,
            cloth_faces: faces,
            cloth,
            body: Some(BodySequence {
                frames: body,
                faces: body_faces,
            }),
            material: reference,
            pinned,
        },
        frame_numbers,
    })
}
