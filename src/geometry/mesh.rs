//! [`Mesh`]: f32 positions and u32 triangles, the shared currency of geometry, body and cloth.

use crate::{Error, Result};
use glam::Vec3;

/// An indexed triangle mesh. Invariant (checked by [`Mesh::new`]): every index is in range and
/// every position is finite.
#[derive(Debug, Clone, PartialEq)]
pub struct Mesh {
    pub positions: Vec<Vec3>,
    pub faces: Vec<[u32; 3]>,
}

impl Mesh {
    /// Builds a mesh, rejecting out-of-range indices and non-finite positions.
    pub fn new(positions: Vec<Vec3>, faces: Vec<[u32; 3]>) -> Result<Self> {
        let n = positions.len();
        if let Some(i) = positions.iter().position(|p| !p.is_finite()) {
            return Err(Error::invalid(
                "mesh positions",
                format!("vertex {i} is not finite: {:?}", positions[i]),
            ));
        }
        for (fi, f) in faces.iter().enumerate() {
            if f.iter().any(|&v| v as usize >= n) {
                return Err(Error::invalid(
                    "mesh faces",
                    format!("face {fi} = {f:?} indexes past the {n} vertices"),
                ));
            }
        }
        Ok(Self { positions, faces })
    }

    pub fn vertex_count(&self) -> usize {
        self.positions.len()
    }

    pub fn face_count(&self) -> usize {
        self.faces.len()
    }

    /// The three corner positions of face `f`.
    #[inline]
    pub fn triangle(&self, f: usize) -> [Vec3; 3] {
        let [a, b, c] = self.faces[f];
        [
            self.positions[a as usize],
            self.positions[b as usize],
            self.positions[c as usize],
        ]
    }

    /// The same connectivity with new positions (same vertex count required).
    pub fn with_positions(&self, positions: Vec<Vec3>) -> Result<Self> {
        if positions.len() != self.positions.len() {
            return Err(Error::invalid(
                "mesh positions",
                format!(
                    "expected {} vertices, got {}",
                    self.positions.len(),
                    positions.len()
                ),
            ));
        }
        Mesh::new(positions, self.faces.clone())
    }

    /// Unit face normals (see [`super::face_normals`]).
    pub fn face_normals(&self) -> Vec<Vec3> {
        super::face_normals(self)
    }

    /// Face areas (see [`super::face_areas`]).
    pub fn face_areas(&self) -> Vec<f32> {
        super::face_areas(self)
    }

    /// Area-weighted vertex normals (see [`super::vertex_normals`]).
    pub fn vertex_normals(&self) -> Vec<Vec3> {
        super::vertex_normals(self)
    }

    /// Unique undirected edges (see [`super::unique_edges`]).
    pub fn edges(&self) -> Vec<[u32; 2]> {
        super::unique_edges(self)
    }

    /// Interior edges with their two faces (see [`super::hinges`]).
    pub fn hinges(&self) -> Vec<super::Hinge> {
        super::hinges(self)
    }

    /// Axis-aligned bounds `(min, max)`; `None` for a mesh without vertices.
    pub fn bounds(&self) -> Option<(Vec3, Vec3)> {
        let first = *self.positions.first()?;
        Some(
            self.positions
                .iter()
                .fold((first, first), |(lo, hi), &p| (lo.min(p), hi.max(p))),
        )
    }
}
