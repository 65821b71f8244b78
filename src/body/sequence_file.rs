//! pica's own motion file: a [`BodySequence`] for any joint tree, stored as `.npz`.
//!
//! Keys: `global_orient (T, 3)`, `joint_pose (T, J − 1, 3)` (axis-angle, the model's joint order),
//! `transl (T, 3)`, `betas (nβ,)`, `expression (T, nψ)`, and `fps` (a 0-d array) when the rate is
//! known. Y-up, metres. Written atomically through [`NpzOut`].

use super::params::BodySequence;
use crate::io::npz::{NpzArchive, NpzOut};
use crate::{Error, Result};
use ndarray::{Array1, Array2, ArrayD, Ix2, Ix3};
use std::path::Path;

impl BodySequence {
    /// Writes the sequence in pica's motion layout (see the module docs).
    pub fn save_npz(&self, path: impl AsRef<Path>) -> Result<()> {
        let mut out = NpzOut::create(path.as_ref())?;
        self.write_npz(&mut out)?;
        out.finish()?;
        Ok(())
    }

    /// Adds the arrays of [`Self::save_npz`] to `out` under its current prefix.
    pub fn write_npz(&self, out: &mut NpzOut) -> Result<()> {
        out.add("global_orient", self.global_orient())?;
        out.add("joint_pose", self.joint_pose())?;
        out.add("transl", self.transl())?;
        out.add("betas", &Array1::from(self.betas().to_vec()))?;
        out.add("expression", self.expression())?;
        if let Some(fps) = self.fps() {
            out.add("fps", &ArrayD::from_elem(vec![], fps))?;
        }
        Ok(())
    }

    /// Reads a file written by [`BodySequence::save_npz`].
    pub fn load_npz(path: impl AsRef<Path>) -> Result<BodySequence> {
        Self::read_npz(&mut NpzArchive::open(path)?)
    }

    /// [`Self::load_npz`] from an open archive, under its current prefix.
    pub fn read_npz(npz: &mut NpzArchive) -> Result<BodySequence> {
        let path = &npz.path().to_path_buf();
        let go = npz.f32("global_orient")?;
        npz.check_shape("global_orient", &go, &[None, Some(3)])?;
        let t = go.shape()[0];
        let jp = npz.f32("joint_pose")?;
        npz.check_shape("joint_pose", &jp, &[Some(t), None, Some(3)])?;
        let tr = npz.f32("transl")?;
        npz.check_shape("transl", &tr, &[Some(t), Some(3)])?;
        let betas = match npz.f32_opt("betas")? {
            Some(b) => {
                npz.check_shape("betas", &b, &[None])?;
                b.iter().copied().collect()
            }
            None => Vec::new(),
        };
        let expression = match npz.f32_opt("expression")? {
            Some(e) => {
                npz.check_shape("expression", &e, &[Some(t), None])?;
                e.into_dimensionality::<Ix2>().expect("checked")
            }
            None => Array2::zeros((t, 0)),
        };
        let fps = match npz.f32_opt("fps")? {
            Some(f) if f.len() == 1 => Some(f.iter().next().copied().expect("one") as f64),
            Some(f) => {
                return Err(Error::format(
                    path,
                    npz.key("fps"),
                    format!("one number, found shape {:?}", f.shape()),
                ));
            }
            None => None,
        };
        BodySequence::new(
            path,
            fps,
            betas,
            go.into_dimensionality::<Ix2>().expect("checked"),
            jp.into_dimensionality::<Ix3>().expect("checked"),
            expression,
            tr.into_dimensionality::<Ix2>().expect("checked"),
        )
    }
}
