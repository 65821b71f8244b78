//! Loader for AMASS motion files (research note `anchor-avatars-formats.md` §1d), SMPL-H and
//! SMPL-X releases: `poses (T, 156)` = root | body 63 | hands 90, or `poses (T, 165)` = root |
//! body 63 | jaw 3 | eyes 6 | hands 90; `trans (T, 3)`; `betas (nβ,)` (optional);
//! `mocap_framerate` (SMPL-H) or `mocap_frame_rate` (SMPL-X). AMASS worlds are Z-up.

use super::model::BodyModel;
use super::params::BodySequence;
use super::rotation::z_up_to_y_up;
use crate::io::npz::NpzArchive;
use crate::{Error, Result};
use ndarray::{Array2, Ix2, s};
use std::path::Path;

/// The frame rate pica simulates and animates at.
pub const TARGET_FPS: f64 = 30.0;

/// An AMASS motion as stored: Z-up world, native joint layout and frame rate.
#[derive(Debug, Clone)]
pub struct AmassMotion {
    /// The raw sequence (Z-up, SMPL-H 52 or SMPL-X 55 joints, source fps).
    pub raw: BodySequence,
}

impl AmassMotion {
    /// Reads an AMASS `.npz`; every shape and key problem names the file and array.
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let mut npz = NpzArchive::open(path)?;
        let poses = npz.f32("poses")?;
        npz.check_shape("poses", &poses, &[None, None])?;
        let (t, width) = (poses.shape()[0], poses.shape()[1]);
        if width != 156 && width != 165 {
            return Err(Error::format(
                path,
                "poses",
                format!(
                    "shape (T, 156) (SMPL-H: 52 joints × 3) or (T, 165) (SMPL-X: 55 joints × 3), \
                     found {:?}",
                    poses.shape()
                ),
            ));
        }
        if t == 0 {
            return Err(Error::format(path, "poses", "at least one frame"));
        }
        let poses = poses.into_dimensionality::<Ix2>().expect("checked");
        let trans = npz.f32("trans")?;
        npz.check_shape("trans", &trans, &[Some(t), Some(3)])?;
        let trans = trans.into_dimensionality::<Ix2>().expect("checked");
        let betas = match npz.f32_opt("betas")? {
            Some(b) => {
                let ok = b.ndim() == 1 || (b.ndim() == 2 && b.shape()[0] >= 1);
                if !ok {
                    return Err(Error::format(
                        path,
                        "betas",
                        format!("shape (nβ,) or (1, nβ), found {:?}", b.shape()),
                    ));
                }
                let cols = *b.shape().last().expect("ndim ≥ 1");
                b.iter().copied().take(cols).collect()
            }
            None => Vec::new(),
        };
        let fps_key = ["mocap_framerate", "mocap_frame_rate"]
            .into_iter()
            .find(|k| npz.has(k))
            .ok_or_else(|| {
                Error::format(
                    path,
                    "mocap_framerate",
                    "a frame rate under mocap_framerate (SMPL-H) or mocap_frame_rate (SMPL-X)",
                )
            })?;
        let fps = npz.f32(fps_key)?;
        let first = fps.iter().next().copied().unwrap_or(0.0);
        if fps.len() != 1 || first.is_nan() || first <= 0.0 {
            return Err(Error::format(
                path,
                fps_key,
                format!("one positive number, found {fps:?}"),
            ));
        }
        let fps = first as f64;
        let j = width / 3;
        let joints = poses
            .slice(s![.., 3..])
            .to_owned()
            .into_shape_with_order((t, j - 1, 3))
            .expect("contiguous");
        let raw = BodySequence::new(
            path,
            Some(fps),
            betas,
            poses.slice(s![.., ..3]).to_owned(),
            joints,
            Array2::zeros((t, 0)),
            trans,
        )?;
        Ok(AmassMotion { raw })
    }

    /// The motion ready to drive `model`: joints adapted to the model's layout
    /// ([`BodySequence::for_model`]), resampled to `target_fps`, and rotated from AMASS' Z-up
    /// into pica's Y-up world with `trans' = R(trans + J_0) − J_0`.
    pub fn to_sequence(&self, model: &BodyModel, target_fps: f64) -> Result<BodySequence> {
        self.raw
            .for_model(model)?
            .resample(target_fps)?
            .rotate_world(z_up_to_y_up(), model)
    }
}
