//! Mesh Laplacians as sparse matrices: the uniform (umbrella) operator and the cotangent operator,
//! with the barycentric vertex areas that turn the latter into the mean-curvature normal.

use super::{CsrMatrix, Mesh, face_areas, unique_edges, vertex_vertex_adjacency};
use crate::Result;

/// The uniform Laplacian `(L x)_i = (1/d_i) Σ_{j ∈ N(i)} (x_j − x_i)` with `d_i` the number of
/// one-ring neighbours (`L = D⁻¹A − I`); rows of isolated vertices are zero.
pub fn uniform_laplacian(mesh: &Mesh) -> Result<CsrMatrix> {
    let adj = vertex_vertex_adjacency(mesh);
    let n = mesh.vertex_count();
    let mut t = Vec::with_capacity(adj.indices().len() + n);
    for i in 0..n {
        let d = adj.degree(i);
        if d == 0 {
            continue;
        }
        let w = 1.0 / d as f32;
        t.extend(adj.row(i).iter().map(|&j| (i as u32, j, w)));
        t.push((i as u32, i as u32, -1.0));
    }
    CsrMatrix::from_triplets(n, n, t)
}

/// The cotangent Laplacian `(L x)_i = Σ_j w_ij (x_j − x_i)`, `w_ij = (cot α_ij + cot β_ij) / 2`
/// with `α_ij, β_ij` the angles opposite edge `ij` in its (one or two) faces. Symmetric, rows sum
/// to zero, negative semi-definite for non-obtuse meshes; `L x / A` (with [`vertex_areas`]) is the
/// discrete Laplace–Beltrami operator, so `L p / A ≈ −2 H n` (mean curvature `H`, outward `n`).
/// Zero-area faces contribute nothing.
pub fn cotangent_laplacian(mesh: &Mesh) -> Result<CsrMatrix> {
    let n = mesh.vertex_count();
    let mut t = Vec::with_capacity(mesh.face_count() * 12);
    for (f, face) in mesh.faces.iter().enumerate() {
        let p = mesh.triangle(f);
        for k in 0..3 {
            // Corner k, opposite edge (i, j).
            let (i, j) = (face[(k + 1) % 3], face[(k + 2) % 3]);
            let u = p[(k + 1) % 3] - p[k];
            let v = p[(k + 2) % 3] - p[k];
            let s = u.cross(v).length();
            if s <= f32::MIN_POSITIVE {
                continue;
            }
            let w = 0.5 * u.dot(v) / s;
            t.push((i, j, w));
            t.push((j, i, w));
            t.push((i, i, -w));
            t.push((j, j, -w));
        }
    }
    CsrMatrix::from_triplets(n, n, t)
}

/// Barycentric (lumped) vertex areas `A_i = Σ_{f ∋ i} A_f / 3`.
pub fn vertex_areas(mesh: &Mesh) -> Vec<f32> {
    let mut a = vec![0.0f32; mesh.vertex_count()];
    for (face, area) in mesh.faces.iter().zip(face_areas(mesh)) {
        for &v in face {
            a[v as usize] += area / 3.0;
        }
    }
    a
}

/// The graph Laplacian `L = A − D` of a mesh's edge graph (unnormalised), for smoothing terms
/// written as `Σ_edges |x_i − x_j|²`.
pub fn graph_laplacian(mesh: &Mesh) -> Result<CsrMatrix> {
    let n = mesh.vertex_count();
    let edges = unique_edges(mesh);
    let t = edges
        .iter()
        .flat_map(|&[a, b]| [(a, b, 1.0), (b, a, 1.0), (a, a, -1.0), (b, b, -1.0)]);
    CsrMatrix::from_triplets(n, n, t)
}

/// Mixed Voronoi vertex areas (Meyer, Desbrun, Schröder & Barr 2003, §3.3): per face, each
/// corner gets its Voronoi share `(|e_ij|² cot γ_k + |e_ik|² cot γ_j) / 8` when the face is
/// non-obtuse, otherwise half the face area at an obtuse corner and a quarter at the others.
/// With [`cotangent_laplacian`], `L p / A_mixed` is a more accurate mean-curvature normal than
/// with barycentric areas on irregular meshes. Sums to the surface area.
pub fn vertex_areas_mixed(mesh: &Mesh) -> Vec<f32> {
    let mut out = vec![0.0f32; mesh.vertex_count()];
    for (f, face) in mesh.faces.iter().enumerate() {
        let p = mesh.triangle(f);
        let area = 0.5 * (p[1] - p[0]).cross(p[2] - p[0]).length();
        if area <= f32::MIN_POSITIVE {
            continue;
        }
        // Corner k's dot product between its two edges (negative: obtuse at k).
        let dots: [f32; 3] =
            std::array::from_fn(|k| (p[(k + 1) % 3] - p[k]).dot(p[(k + 2) % 3] - p[k]));
        if let Some(obtuse) = dots.iter().position(|&d| d < 0.0) {
            for k in 0..3 {
                out[face[k] as usize] += if k == obtuse { area / 2.0 } else { area / 4.0 };
            }
            continue;
        }
        let cot: [f32; 3] = std::array::from_fn(|k| dots[k] / (2.0 * area));
        for k in 0..3 {
            let (j, l) = ((k + 1) % 3, (k + 2) % 3);
            let e_kj = (p[j] - p[k]).length_squared();
            let e_kl = (p[l] - p[k]).length_squared();
            out[face[k] as usize] += (e_kj * cot[l] + e_kl * cot[j]) / 8.0;
        }
    }
    out
}
