//! What a training run reads: the capture (with its train/test split), the body model, the
//! per-frame body parameters of the selected frames and the clothing template.

use super::config::{ClothingSource, DataConfig};
use crate::avatar::AvatarInit;
use crate::avatar::clothing_cut::cut_clothing;
use crate::avatar::template::reconstruct_template;
use crate::body::{BodyModel, BodySequence};
use crate::capture::{Capture, CaptureOptions, FrameRange, SplitSpec};
use crate::geometry::Mesh;
use crate::{Error, Result};
use ndarray::Axis;
use std::path::{Path, PathBuf};

/// File names `pica synth` writes next to the images.
pub const BODY_MODEL_FILE: &str = "body_model.npz";
pub const CLOTHING_FILE: &str = "garment_template.obj";

/// Opens `dir` with the config's scale, frames and an even split of `train_views` cameras.
pub fn open_capture(dir: &Path, data: &DataConfig) -> Result<Capture> {
    let frames = if data.frames.is_empty() {
        FrameRange::default()
    } else {
        data.frames.parse()?
    };
    let options = CaptureOptions {
        scale: data.scale,
        frames,
        split: if data.train_views == 0 {
            SplitSpec::AllTrain
        } else {
            SplitSpec::EvenTrain(data.train_views)
        },
        ..CaptureOptions::default()
    };
    let capture = Capture::open(dir, &options)?;
    if capture.body().is_none() {
        return Err(Error::format(
            dir.join("smpl_params.npz"),
            "smpl_params.npz",
            "per-frame body parameters next to the images (the avatar is driven by them)",
        ));
    }
    Ok(capture)
}

/// The body model file of a run: the config's, else the capture's `body_model.npz`.
pub fn body_model_path(capture: &Capture, data: &DataConfig) -> PathBuf {
    data.body_model
        .clone()
        .unwrap_or_else(|| capture.root().join(BODY_MODEL_FILE))
}

/// Rows `frames` of `seq` (frame numbers), as a new sequence.
pub fn select_frames(seq: &BodySequence, frames: &[u32]) -> Result<BodySequence> {
    let idx: Vec<usize> = frames.iter().map(|&f| f as usize).collect();
    if let Some(&bad) = idx.iter().find(|&&i| i >= seq.frame_count()) {
        return Err(Error::format(
            seq.source(),
            "frames",
            format!("a row for frame {bad}; the file has {}", seq.frame_count()),
        ));
    }
    BodySequence::new(
        seq.source(),
        seq.fps(),
        seq.betas().to_vec(),
        seq.global_orient().select(Axis(0), &idx),
        seq.joint_pose().select(Axis(0), &idx),
        seq.expression().select(Axis(0), &idx),
        seq.transl().select(Axis(0), &idx),
    )
}

/// Reads an OBJ as a triangle [`Mesh`], naming the file in errors.
pub fn read_mesh(path: &Path) -> Result<Mesh> {
    Ok(crate::geometry::read_obj(path)?.mesh)
}

/// Everything [`crate::avatar::Avatar::new`] needs, read from `capture` and the config.
pub fn avatar_init(capture: &Capture, data: &DataConfig) -> Result<AvatarInit> {
    let (body, poses) = body_and_poses(capture, data)?;
    let clothing = clothing_mesh(&body, &poses, capture, data)?;
    Ok(AvatarInit {
        body,
        poses,
        clothing,
    })
}

/// The clothing mesh a run was initialised from, in the run folder: written when a run starts and
/// read back whenever the run is loaded again (resume, `pica eval`, `pica animate`, `pica tryon`),
/// so a clothed template or a cut is computed once per run. Rust writes each coordinate in its
/// shortest round-trip form, so the mesh reads back bit for bit.
pub const CLOTHING_INIT_FILE: &str = "clothing_init.obj";

/// How [`avatar_init_for_run`] treats the run's [`CLOTHING_INIT_FILE`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ClothingInit {
    /// A fresh run: compute the clothing and (over)write the file.
    Compute,
    /// A run being continued or loaded: read the file when there is one, else compute.
    Reuse,
}

/// [`avatar_init`] for the run folder `run` (see [`CLOTHING_INIT_FILE`]).
pub fn avatar_init_for_run(
    capture: &Capture,
    data: &DataConfig,
    run: &Path,
    mode: ClothingInit,
) -> Result<AvatarInit> {
    let (body, poses) = body_and_poses(capture, data)?;
    let path = run.join(CLOTHING_INIT_FILE);
    let clothing = match (&data.clothing, mode) {
        (ClothingSource::None, _) => None,
        (_, ClothingInit::Reuse) if path.exists() => Some(read_mesh(&path)?),
        _ => {
            let mesh = clothing_mesh(&body, &poses, capture, data)?;
            if let Some(m) = &mesh {
                let written = crate::io::create_dir(run)
                    .and_then(|_| crate::geometry::write_mesh_obj(&path, m));
                match (written, mode) {
                    (Err(e), ClothingInit::Compute) => return Err(e),
                    // An older run loaded again: the cache is a convenience, not a requirement.
                    (Err(e), ClothingInit::Reuse) => {
                        tracing::warn!(
                            "could not cache the clothing mesh in {}: {e}",
                            path.display()
                        )
                    }
                    (Ok(()), _) => {}
                }
            }
            mesh
        }
    };
    Ok(AvatarInit {
        body,
        poses,
        clothing,
    })
}

/// The body model and the per-frame body parameters of the selected frames, fitted to it.
fn body_and_poses(capture: &Capture, data: &DataConfig) -> Result<(BodyModel, BodySequence)> {
    let model_path = body_model_path(capture, data);
    let body = BodyModel::load_npz(&model_path)?;
    let seq = capture.body().ok_or_else(|| {
        Error::format(
            capture.root().join("smpl_params.npz"),
            "smpl_params.npz",
            "per-frame body parameters",
        )
    })?;
    let poses = fit_sequence(&select_frames(seq, capture.frames())?, &body)?;
    Ok((body, poses))
}

/// The clothing template of `data.clothing` (`None` for a single-layer avatar).
fn clothing_mesh(
    body: &BodyModel,
    poses: &BodySequence,
    capture: &Capture,
    data: &DataConfig,
) -> Result<Option<Mesh>> {
    Ok(match &data.clothing {
        ClothingSource::None => None,
        ClothingSource::Capture => Some(read_mesh(&capture.root().join(CLOTHING_FILE))?),
        ClothingSource::File(p) => Some(read_mesh(p)?),
        ClothingSource::Cut => Some(cut_clothing(body, poses, capture, &data.cut)?.mesh),
        ClothingSource::Template => {
            let template = reconstruct_template(body, poses, capture, &data.template)?;
            for warning in &template.report.warnings {
                tracing::warn!("clothed template: {warning}");
            }
            Some(template.clothing.mesh)
        }
    })
}

/// `seq` expressed on `body`'s skeleton: an SMPL-X-layout sequence (as `smpl_params.npz` holds)
/// on a named non-SMPL-X skeleton (the CC0 MakeHuman body) goes through the joint roles
/// ([`crate::synth::motion::smpl_params::smplx_to_model`]); anything else through
/// [`BodySequence::for_model`].
pub fn fit_sequence(seq: &BodySequence, body: &BodyModel) -> Result<BodySequence> {
    if seq.layout() == crate::body::JointLayout::SmplX && body.joint_count() != 55 {
        crate::synth::motion::smpl_params::smplx_to_model(seq, body)
    } else {
        seq.for_model(body)
    }
}
