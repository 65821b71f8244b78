//! GaMeS face frames (PICA §3.1, after Waczyńska et al. 2024): the rotation and the in-plane
//! lengths that orient and scale the flat Gaussians anchored on each face.

use super::Mesh;
use glam::{Mat3, Vec3};

/// The frame of one face `(p1, p2, p3)` with centre `c = (p1 + p2 + p3) / 3`:
/// `r1 = n` (unit face normal), `r2 = (p1 − c) / |p1 − c|`, `r3 = r1 × r2`, stored as
/// `rotation = [r1 r2 r3]` (columns), plus `lengths = [|p1 − c|, |p2 − c|]`, which scale the
/// Gaussian's per-Gaussian factors: `S = [ε, |p1 − c| s2, |p2 − c| s3]`. (`p1, p2` are the face's
/// first two corners, `faces[f][0]` and `faces[f][1]`.)
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FaceFrame {
    pub rotation: Mat3,
    pub centre: Vec3,
    pub lengths: [f32; 2],
}

/// The GaMeS frame of a triangle. `r2 ⟂ r1` holds exactly up to rounding because `p1 − c` lies in
/// the face plane. A degenerate (zero-area) face gets a deterministic orthonormal frame built
/// around `r2` (or the x axis when `p1 = c`), so the rotation is always orthonormal.
pub fn face_frame(p1: Vec3, p2: Vec3, p3: Vec3) -> FaceFrame {
    let centre = (p1 + p2 + p3) / 3.0;
    let d1 = p1 - centre;
    let l1 = d1.length();
    let l2 = (p2 - centre).length();
    let n = (p2 - p1).cross(p3 - p1).normalize_or_zero();
    let (r1, r2) = if n != Vec3::ZERO && l1 > 0.0 {
        // Re-orthogonalise against rounding: r2 is the unit in-plane part of p1 − c.
        let r2 = (d1 - n * n.dot(d1)).normalize_or_zero();
        if r2 == Vec3::ZERO {
            fallback(d1)
        } else {
            (n, r2)
        }
    } else {
        fallback(d1)
    };
    let r3 = r1.cross(r2);
    FaceFrame {
        rotation: Mat3::from_cols(r1, r2, r3),
        centre,
        lengths: [l1, l2],
    }
}

fn fallback(d1: Vec3) -> (Vec3, Vec3) {
    let r2 = d1.try_normalize().unwrap_or(Vec3::X);
    (r2.any_orthonormal_vector(), r2)
}

/// GaMeS frames of every face.
pub fn face_frames(mesh: &Mesh) -> Vec<FaceFrame> {
    (0..mesh.face_count())
        .map(|f| {
            let [a, b, c] = mesh.triangle(f);
            face_frame(a, b, c)
        })
        .collect()
}
