//! Surface fairing and clean-up for reconstructed meshes: Taubin's λ|μ smoothing and keeping
//! the largest connected piece.

use super::{Mesh, connected_components, vertex_vertex_adjacency};
use crate::{Error, Result};
use glam::Vec3;

/// Taubin λ|μ smoothing (Taubin, "A signal processing approach to fair surface design",
/// SIGGRAPH 1995): `iterations` pairs of the umbrella step `x ← x + s · (mean(N(x)) − x)`, first
/// with `s = λ` (shrinks), then with `s = μ < −λ` (inflates back), so the mesh loses its
/// high-frequency noise (voxel staircases) without the shrinkage of plain Laplacian smoothing.
/// Typical `λ = 0.5`, `μ = −0.53`. Connectivity is unchanged.
pub fn taubin_smooth(mesh: &Mesh, iterations: usize, lambda: f32, mu: f32) -> Result<Mesh> {
    if !(lambda > 0.0 && lambda < 1.0 && mu < -lambda && mu > -1.0) {
        return Err(Error::invalid(
            "Taubin smoothing",
            format!("0 < λ < 1 and −1 < μ < −λ, got λ = {lambda}, μ = {mu}"),
        ));
    }
    let adjacency = vertex_vertex_adjacency(mesh);
    let mut x = mesh.positions.clone();
    let step = |x: &[Vec3], s: f32| -> Vec<Vec3> {
        (0..x.len())
            .map(|v| {
                let row = adjacency.row(v);
                if row.is_empty() {
                    return x[v];
                }
                let mean = row.iter().map(|&w| x[w as usize]).sum::<Vec3>() / row.len() as f32;
                x[v] + s * (mean - x[v])
            })
            .collect()
    };
    for _ in 0..iterations {
        x = step(&x, lambda);
        x = step(&x, mu);
    }
    mesh.with_positions(x)
}

/// The vertex-connected component of `mesh` with the most faces (ties: the one with the
/// smallest vertex), vertices re-indexed in ascending order; errors on a mesh without faces.
pub fn largest_component(mesh: &Mesh) -> Result<Mesh> {
    if mesh.faces.is_empty() {
        return Err(Error::invalid("largest component", "the mesh has no faces"));
    }
    let (component, count) = connected_components(&vertex_vertex_adjacency(mesh));
    let mut faces_in = vec![0usize; count];
    for f in &mesh.faces {
        faces_in[component[f[0] as usize] as usize] += 1;
    }
    let best = (0..count)
        .max_by_key(|&c| (faces_in[c], usize::MAX - c))
        .unwrap_or(0) as u32;
    let mut new_index = vec![u32::MAX; mesh.vertex_count()];
    let mut positions = Vec::new();
    for v in 0..mesh.vertex_count() {
        if component[v] == best {
            new_index[v] = positions.len() as u32;
            positions.push(mesh.positions[v]);
        }
    }
    let faces = mesh
        .faces
        .iter()
        .filter(|f| component[f[0] as usize] == best)
        .map(|f| f.map(|v| new_index[v as usize]))
        .collect();
    Mesh::new(positions, faces)
}
