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

/// Total surface area `Σ_f A_f`.
pub fn surface_area(mesh: &Mesh) -> f32 {
    face_areas(mesh).iter().map(|&a| a as f64).sum::<f64>() as f32
}
