//! Surface queries used by the importer on top of [`crate::geometry::TriangleBvh`]: attribute
//! transfer by closest point + barycentric interpolation, and joints written as sparse convex
//! combinations of surface vertices.

use crate::geometry::{ClosestPoint, Mesh, TriangleBvh};
use glam::{DVec3, Vec3};

/// Interpolates per-vertex rows of `values` (row-major, `width` per vertex) at a surface point.
pub fn interpolate_row(
    mesh: &Mesh,
    values: &[f32],
    width: usize,
    at: &ClosestPoint,
    out: &mut [f32],
) {
    out.iter_mut().for_each(|x| *x = 0.0);
    let f = mesh.faces[at.face as usize];
    for k in 0..3 {
        let w = at.bary[k];
        let row = &values[f[k] as usize * width..(f[k] as usize + 1) * width];
        for (o, v) in out.iter_mut().zip(row) {
            *o += w * v;
        }
    }
}

/// A joint position written as a convex combination of mesh vertices.
#[derive(Debug, Clone, PartialEq)]
pub struct VertexCombination {
    /// `(vertex, weight)`, weights ≥ 0 summing to 1.
    pub weights: Vec<(u32, f64)>,
    /// Distance between the combination and the point it stands for (0 up to rounding when the
    /// point is inside the closed mesh; the closest-point distance otherwise).
    pub residual: f64,
}

/// Directions tried for the chord through a joint: 3 axes, 6 face and 4 body diagonals.
fn chord_directions() -> Vec<DVec3> {
    let mut d = vec![DVec3::X, DVec3::Y, DVec3::Z];
    for (a, b) in [
        (DVec3::X, DVec3::Y),
        (DVec3::Y, DVec3::Z),
        (DVec3::Z, DVec3::X),
    ] {
        d.push((a + b).normalize());
        d.push((a - b).normalize());
    }
    for s in [
        DVec3::new(1.0, 1.0, 1.0),
        DVec3::new(1.0, 1.0, -1.0),
        DVec3::new(1.0, -1.0, 1.0),
        DVec3::new(-1.0, 1.0, 1.0),
    ] {
        d.push(s.normalize());
    }
    d
}

/// Line–triangle intersection (Möller–Trumbore, two-sided, any `t`): `(t, [wa, wb, wc])`.
fn line_triangle(o: DVec3, d: DVec3, a: DVec3, b: DVec3, c: DVec3) -> Option<(f64, [f64; 3])> {
    let e1 = b - a;
    let e2 = c - a;
    let pv = d.cross(e2);
    let det = e1.dot(pv);
    if det.abs() < 1e-14 * e1.length() * e2.length() {
        return None;
    }
    let inv = 1.0 / det;
    let tv = o - a;
    let u = tv.dot(pv) * inv;
    if !(-1e-12..=1.0 + 1e-12).contains(&u) {
        return None;
    }
    let qv = tv.cross(e1);
    let v = d.dot(qv) * inv;
    if v < -1e-12 || u + v > 1.0 + 1e-12 {
        return None;
    }
    let t = e2.dot(qv) * inv;
    let (u, v) = (u.clamp(0.0, 1.0), v.clamp(0.0, 1.0 - u.clamp(0.0, 1.0)));
    Some((t, [1.0 - u - v, u, v]))
}

/// Writes `p` as a sparse convex combination of at most six vertices of `mesh` whose value on
/// the mesh is `p` itself (up to rounding): among 13 lines through `p`, the one with the shortest
/// chord `[a, b]` between its nearest surface hits on either side; then
/// `p = α·a + (1−α)·b`, `α = −t_b / (t_a − t_b)`, with `a`, `b` barycentric in their triangles.
/// When no line hits the surface on both sides (`p` outside a closed mesh, or the mesh open
/// around it), falls back to the barycentric weights of the closest surface point and reports
/// its distance as the residual.
pub fn convex_vertex_combination(mesh: &Mesh, tree: &TriangleBvh, p: DVec3) -> VertexCombination {
    let tris: Vec<[DVec3; 3]> = (0..mesh.face_count())
        .map(|f| mesh.triangle(f).map(Vec3::as_dvec3))
        .collect();
    let mut best: Option<(f64, VertexCombination)> = None;
    for d in chord_directions() {
        let mut ahead: Option<(f64, usize, [f64; 3])> = None;
        let mut behind: Option<(f64, usize, [f64; 3])> = None;
        for (fi, [a, b, c]) in tris.iter().enumerate() {
            if let Some((t, w)) = line_triangle(p, d, *a, *b, *c) {
                if t >= 0.0 {
                    if ahead.is_none_or(|(ta, _, _)| t < ta) {
                        ahead = Some((t, fi, w));
                    }
                } else if behind.is_none_or(|(tb, _, _)| t > tb) {
                    behind = Some((t, fi, w));
                }
            }
        }
        let (Some((ta, fa, wa)), Some((tb, fb, wb))) = (ahead, behind) else {
            continue;
        };
        let len = ta - tb;
        if best.as_ref().is_some_and(|(l, _)| *l <= len) {
            continue;
        }
        let alpha = if len > 0.0 { -tb / len } else { 0.5 };
        let mut weights: Vec<(u32, f64)> = Vec::with_capacity(6);
        for (f, w, s) in [(fa, wa, alpha), (fb, wb, 1.0 - alpha)] {
            for (&v, wk) in mesh.faces[f].iter().zip(w) {
                let x = s * wk;
                if x <= 0.0 {
                    continue;
                }
                match weights.iter_mut().find(|(u, _)| *u == v) {
                    Some((_, acc)) => *acc += x,
                    None => weights.push((v, x)),
                }
            }
        }
        let total: f64 = weights.iter().map(|(_, w)| w).sum();
        weights.iter_mut().for_each(|(_, w)| *w /= total);
        let residual = (combine(mesh, &weights) - p).length();
        best = Some((len, VertexCombination { weights, residual }));
    }
    if let Some((_, c)) = best {
        return c;
    }
    let sp = tree
        .closest_point(p.as_vec3())
        .expect("a finite joint position");
    let f = mesh.faces[sp.face as usize];
    let weights: Vec<(u32, f64)> = (0..3)
        .filter(|&k| sp.bary[k] > 0.0)
        .map(|k| (f[k], sp.bary[k] as f64))
        .collect();
    let residual = (combine(mesh, &weights) - p).length();
    VertexCombination { weights, residual }
}

fn combine(mesh: &Mesh, weights: &[(u32, f64)]) -> DVec3 {
    weights
        .iter()
        .map(|&(v, w)| mesh.positions[v as usize].as_dvec3() * w)
        .sum()
}
