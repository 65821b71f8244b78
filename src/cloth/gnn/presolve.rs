//! HOOD's one-off collision pre-solve before a rollout's first step
//! (`runners/utils/collision.py::CollisionPreprocessor`, applied at step 0 of every training
//! rollout and inference rollout; research note §5.4).
//!
//! For each cloth vertex `x`: the body face whose centroid is nearest to `x` (HOOD's k = 1
//! search over face centres, not the closest point on the surface), its unit normal
//! `n = (v₂ − v₁) × (v₀ − v₁) / ‖·‖` (HOOD's `FaceNormals`, the counter-clockwise normal) and
//! the signed distance `d = (x − c)·n` to that centroid's plane; where `d < ε` (HOOD
//! `push_eps`, 2 mm) the vertex moves along the normal to `d = ε`: `x ← x + (ε − d) n`. HOOD
//! applies it to the current and the previous positions alike.

use crate::geometry::PointTree;
use crate::{Error, Result};
use glam::Vec3;

/// What [`collision_presolve`] did to one set of positions.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PresolveReport {
    /// Vertices moved.
    pub moved: usize,
    /// Largest move, m.
    pub max_shift: f32,
}

/// Face centroids and unit normals of a body mesh (degenerate faces get a zero normal and so
/// never push).
fn face_frames(body: &[Vec3], faces: &[[u32; 3]]) -> Result<(Vec<Vec3>, Vec<Vec3>)> {
    let mut centres = Vec::with_capacity(faces.len());
    let mut normals = Vec::with_capacity(faces.len());
    for (k, f) in faces.iter().enumerate() {
        let v = |i: usize| -> Result<Vec3> {
            body.get(f[i] as usize).copied().ok_or_else(|| {
                Error::invalid(
                    "body faces",
                    format!(
                        "vertex indices below {} (face {k} names vertex {})",
                        body.len(),
                        f[i]
                    ),
                )
            })
        };
        let (v0, v1, v2) = (v(0)?, v(1)?, v(2)?);
        centres.push((v0 + v1 + v2) / 3.0);
        normals.push((v2 - v1).cross(v0 - v1).normalize_or_zero());
    }
    Ok((centres, normals))
}

/// Pushes `cloth` out of the body to `push_eps` along the nearest face centroid's normal (see
/// the module doc); as HOOD's rule, vertices outside but nearer than `push_eps` to that plane
/// move too. Does nothing without body faces or with `push_eps ≤ 0`.
pub fn collision_presolve(
    cloth: &mut [Vec3],
    body: &[Vec3],
    faces: &[[u32; 3]],
    push_eps: f32,
) -> Result<PresolveReport> {
    let mut report = PresolveReport::default();
    if faces.is_empty() || cloth.is_empty() || push_eps <= 0.0 {
        return Ok(report);
    }
    let (centres, normals) = face_frames(body, faces)?;
    let tree = PointTree::new(&centres)?;
    let nearest = tree.nearest_batch(cloth)?;
    for (x, nb) in cloth.iter_mut().zip(nearest) {
        let k = nb.index as usize;
        let n = normals[k];
        let d = (*x - centres[k]).dot(n);
        if d < push_eps && n != Vec3::ZERO {
            let shift = push_eps - d;
            *x += shift * n;
            report.moved += 1;
            report.max_shift = report.max_shift.max(shift);
        }
    }
    Ok(report)
}
