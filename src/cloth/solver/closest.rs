//! Closest points on the body surface in the solver's f64 world, over `pica::geometry`'s BVH
//! (built in f32; the closest point is re-evaluated in f64 from its barycentrics, and the face
//! normal is computed in f64).

use crate::geometry::{Mesh, TriangleBvh};
use crate::{Error, Result};
use glam::DVec3;

/// A closest point on the body surface.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfacePoint {
    pub face: usize,
    pub point: DVec3,
    pub barycentric: [f64; 3],
    pub distance: f64,
    /// Unit normal of the face (from its winding; outward for an outward-wound body).
    pub normal: DVec3,
}

/// One body mesh at one instant, ready for closest-point queries.
pub struct BodySurface<'a> {
    positions: &'a [DVec3],
    faces: &'a [[usize; 3]],
    bvh: TriangleBvh,
}

/// The unit normal of face `f` of `positions` (zero for a degenerate face).
pub fn face_normal(positions: &[DVec3], f: [usize; 3]) -> DVec3 {
    (positions[f[1]] - positions[f[0]])
        .cross(positions[f[2]] - positions[f[0]])
        .normalize_or_zero()
}

impl<'a> BodySurface<'a> {
    /// Indexes `faces` of `positions`; errors on an empty or invalid mesh.
    pub fn new(positions: &'a [DVec3], faces: &'a [[usize; 3]]) -> Result<Self> {
        if faces.iter().flatten().any(|&v| v > u32::MAX as usize) {
            return Err(Error::invalid("body mesh", "a vertex index exceeds u32"));
        }
        let mesh = Mesh::new(
            positions.iter().map(|p| p.as_vec3()).collect(),
            faces.iter().map(|f| f.map(|v| v as u32)).collect(),
        )?;
        Ok(Self {
            positions,
            faces,
            bvh: TriangleBvh::new(&mesh)?,
        })
    }

    /// The closest surface point to `p` within `max_distance` (any distance for ∞).
    pub fn closest(&self, p: DVec3, max_distance: f64) -> Option<SurfacePoint> {
        let q = p.as_vec3();
        let cp = if max_distance.is_finite() {
            self.bvh.closest_point_within(q, max_distance as f32)?
        } else {
            self.bvh.closest_point(q)?
        };
        let face = cp.face as usize;
        let f = self.faces[face];
        let b = cp.bary.map(|w| w as f64);
        let point =
            self.positions[f[0]] * b[0] + self.positions[f[1]] * b[1] + self.positions[f[2]] * b[2];
        Some(SurfacePoint {
            face,
            point,
            barycentric: b,
            distance: (p - point).length(),
            normal: face_normal(self.positions, f),
        })
    }
}
