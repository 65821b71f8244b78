//! Loader for Animatable Gaussians' per-sequence `smpl_params.npz` (research note
//! `anchor-avatars-formats.md` §1c): SMPL-X parameters, one row per capture frame, hands as full
//! axis-angle in the flat-hand convention (`flat_hand_mean=True`, no mean added).
//!
//! Keys: `betas (1, nβ)` or `(nβ,)`, `global_orient (N, 3)`, `transl (N, 3)`, `body_pose (N, 63)`,
//! and optionally `jaw_pose (N, 3)`, `leye_pose (N, 3)`, `reye_pose (N, 3)`,
//! `left_hand_pose (N, 45)`, `right_hand_pose (N, 45)`, `expression (N, nψ)` (zero when absent).

use super::params::BodySequence;
use crate::io::npz::NpzArchive;
use crate::{Error, Result};
use ndarray::{Array2, Array3, Ix2, s};
use std::path::Path;

/// Reads `name` as an (N, cols) float array; `n` fixes the row count when known.
fn rows(npz: &mut NpzArchive, name: &str, n: Option<usize>, cols: usize) -> Result<Array2<f32>> {
    let a = npz.f32(name)?;
    let a = if a.ndim() == 3 && a.shape()[2] == 3 && a.shape()[1] * 3 == cols {
        // (N, k, 3) per-joint layout is accepted as well.
        let sh = a.shape().to_vec();
        a.into_shape_with_order(ndarray::IxDyn(&[sh[0], cols]))
            .expect("contiguous")
    } else {
        a
    };
    npz.check_shape(name, &a, &[n, Some(cols)])?;
    Ok(a.into_dimensionality::<Ix2>().expect("checked"))
}

fn rows_opt(
    npz: &mut NpzArchive,
    name: &str,
    n: usize,
    cols: usize,
) -> Result<Option<Array2<f32>>> {
    if npz.has(name) {
        rows(npz, name, Some(n), cols).map(Some)
    } else {
        Ok(None)
    }
}

/// Loads an Animatable-Gaussians `smpl_params.npz` as a 55-joint SMPL-X sequence (eyes zero
/// unless `leye_pose`/`reye_pose` are present). The frame rate is unknown (`fps() == None`).
pub fn load_smpl_params(path: impl AsRef<Path>) -> Result<BodySequence> {
    let path = path.as_ref();
    let mut npz = NpzArchive::open(path)?;
    let global_orient = rows(&mut npz, "global_orient", None, 3)?;
    let n = global_orient.nrows();
    let transl = rows(&mut npz, "transl", Some(n), 3)?;
    let body_pose = rows(&mut npz, "body_pose", Some(n), 63).map_err(|e| match e {
        Error::Format {
            path,
            field,
            expected,
        } => Error::Format {
            path,
            field,
            expected: format!("{expected} (21 SMPL-X body joints × 3, axis-angle)"),
        },
        e => e,
    })?;
    let betas = npz.f32("betas")?;
    let betas: Vec<f32> = match betas.shape() {
        [_] => betas.iter().copied().collect(),
        [r, _] if *r >= 1 => betas.slice(s![0, ..]).iter().copied().collect(), // only row 0 is used
        sh => {
            return Err(Error::format(
                path,
                "betas",
                format!("shape (1, nβ) or (nβ,), found {sh:?}"),
            ));
        }
    };
    let mut joints = Array3::<f32>::zeros((n, 54, 3));
    let mut put = |first_joint: usize, a: &Array2<f32>| {
        let k = a.ncols() / 3;
        let a3 = a
            .view()
            .into_shape_with_order((n, k, 3))
            .expect("contiguous");
        // `joints` excludes the root: SMPL-X joint j sits at index j − 1.
        joints
            .slice_mut(s![.., first_joint - 1..first_joint - 1 + k, ..])
            .assign(&a3);
    };
    put(1, &body_pose.as_standard_layout().to_owned());
    for (name, first, cols) in [
        ("jaw_pose", 22, 3),
        ("leye_pose", 23, 3),
        ("reye_pose", 24, 3),
        ("left_hand_pose", 25, 45),
        ("right_hand_pose", 40, 45),
    ] {
        let a = rows_opt(&mut npz, name, n, cols).map_err(|e| match e {
            Error::Format {
                path,
                field,
                expected,
            } if cols == 45 => Error::Format {
                path,
                field,
                expected: format!(
                    "{expected} (15 joints × 3 axis-angle; PCA hand coefficients are not supported)"
                ),
            },
            e => e,
        })?;
        if let Some(a) = a {
            put(first, &a.as_standard_layout().to_owned());
        }
    }
    let expression = match npz.f32_opt("expression")? {
        Some(e) => {
            npz.check_shape("expression", &e, &[Some(n), None])?;
            e.into_dimensionality::<Ix2>().expect("checked")
        }
        None => Array2::zeros((n, 0)),
    };
    BodySequence::new(path, None, betas, global_orient, joints, expression, transl)
}
