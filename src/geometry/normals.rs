//! Face normals, face areas and area-weighted vertex normals.

use super::Mesh;
use glam::Vec3;

/// The unnormalised normal `(p1 − p0) × (p2 − p0)` of face `f`; its length is twice the area.
#[inline]
pub fn face_cross(mesh: &Mesh, f: usize) -> Vec3 {
    let [a, b, c] = mesh.triangle(f);
    (b - a).cross(c - a)
}

/// Unit face normals `n_f = (p1 − p0) × (p2 − p0) / |…|` (counter-clockwise faces point out);
/// zero for degenerate faces.
pub fn face_normals(mesh: &Mesh) -> Vec<Vec3> {
    (0..mesh.face_count())
        .map(|f| face_cross(mesh, f).normalize_or_zero())
        .collect()
}

/// Face areas `A_f = |(p1 − p0) × (p2 − p0)| / 2`.
pub fn face_areas(mesh: &Mesh) -> Vec<f32> {
    (0..mesh.face_count())
        .map(|f| 0.5 * face_cross(mesh, f).length())
        .collect()
}

/// Area-weighted vertex normals `n_v = normalize(Σ_{f ∋ v} A_f n_f)`, computed as the normalised
/// sum of the incident faces' cross products (`|cross| = 2 A_f`). Zero for isolated vertices.
pub fn vertex_normals(mesh: &Mesh) -> Vec<Vec3> {
    let mut acc = vec![Vec3::ZERO; mesh.vertex_count()];
    for (f, face) in mesh.faces.iter().enumerate() {
        let n = face_cross(mesh, f);
        for &v in face {
            acc[v as usize] += n;
        }
    }
    acc.into_iter().map(Vec3::normalize_or_zero).collect()
}

/// Angle-weighted vertex normals (Thürmer & Wüthrich 1998; the pseudo-normals of Bærentzen &
/// Aanæs 2005): `n_v = normalize(Σ_{f ∋ v} θ_{f,v} n_f)` with `θ_{f,v}` the corner angle of face
/// `f` at `v`. Unlike area weighting they do not depend on how a flat region is triangulated
/// (a cube corner gets `(±1, ±1, ±1)/√3` whatever the diagonals), and they give a correct
/// inside/outside sign for the closest point at a vertex. Zero for isolated vertices.
pub fn vertex_normals_angle_weighted(mesh: &Mesh) -> Vec<Vec3> {
    let mut acc = vec![Vec3::ZERO; mesh.vertex_count()];
    for (f, face) in mesh.faces.iter().enumerate() {
        let n = face_cross(mesh, f).normalize_or_zero();
        if n == Vec3::ZERO {
            continue;
        }
        let p = mesh.triangle(f);
        for k in 0..3 {
            let u = (p[(k + 1) % 3] - p[k]).normalize_or_zero();
            let w = (p[(k + 2) % 3] - p[k]).normalize_or_zero();
            let angle = u.dot(w).clamp(-1.0, 1.0).acos();
            acc[face[k] as usize] += angle * n;
        }
    }
    acc.into_iter().map(Vec3::normalize_or_zero).collect()
}

/// Total surface area `Σ_f A_f`.
pub fn surface_area(mesh: &Mesh) -> f32 {
    face_areas(mesh).iter().map(|&a| a as f64).sum::<f64>() as f32
}
