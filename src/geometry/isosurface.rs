//! Iso-surface extraction from a scalar field sampled on a regular grid, by marching
//! tetrahedra over the Freudenthal (Kuhn) split of every grid cell into six tetrahedra that share
//! the cell's main diagonal (Doi & Koide, "An efficient method of triangulating equi-valued
//! surfaces by using tetrahedral cells", 1991).
//!
//! Why tetrahedra and not the 256-case marching-cubes table: a tetrahedron has no ambiguous
//! case, and the Freudenthal split triangulates every shared cell face the same way from both
//! sides, so the piecewise-linear level set is exactly the surface returned — a closed,
//! edge- and vertex-manifold triangle mesh whenever the field is below the level on the grid's
//! border (the caller pads the grid). [`crate::geometry::decimate::decimate`] requires exactly
//! that input. The cost is about twice the triangles of marching cubes, which the decimation
//! removes anyway.
//!
//! Each surface vertex lies on a grid edge or cell diagonal `(a, b)` where the field crosses
//! `level`, at `a + t (b − a)` with `t = (level − f_a) / (f_b − f_a)` (linear interpolation, the
//! sub-voxel accuracy of the method), clamped to `[T_MIN, 1 − T_MIN]` so no two vertices
//! coincide and no face degenerates. Vertices are shared between the tetrahedra around an edge,
//! so the mesh is connected. Faces are oriented with normals pointing from `f > level` (inside)
//! to `f ≤ level` (outside).

use super::Mesh;
use crate::{Error, Result};
use glam::Vec3;
use std::collections::HashMap;

/// Smallest interpolation parameter along an edge (see the module doc).
const T_MIN: f32 = 0.01;

/// A scalar field on the points `origin + spacing · (i, j, k)`, `0 ≤ i < nx` etc., stored
/// x-fastest: `values[i + nx (j + ny k)]`.
#[derive(Debug, Clone)]
pub struct ScalarGrid {
    pub origin: Vec3,
    pub spacing: f32,
    pub dims: [usize; 3],
    pub values: Vec<f32>,
}

impl ScalarGrid {
    /// Checks the sizes: at least 2 points per axis, `values.len() = nx·ny·nz`, spacing > 0.
    pub fn new(origin: Vec3, spacing: f32, dims: [usize; 3], values: Vec<f32>) -> Result<Self> {
        if dims.iter().any(|&n| n < 2) {
            return Err(Error::invalid(
                "scalar grid",
                format!("at least 2 points per axis, got {dims:?}"),
            ));
        }
        if values.len() != dims[0] * dims[1] * dims[2] {
            return Err(Error::invalid(
                "scalar grid",
                format!("{} values for {dims:?} points", values.len()),
            ));
        }
        if !(spacing > 0.0 && spacing.is_finite()) {
            return Err(Error::invalid(
                "scalar grid",
                format!("a positive spacing, got {spacing}"),
            ));
        }
        Ok(Self {
            origin,
            spacing,
            dims,
            values,
        })
    }

    /// Flat index of grid point `(i, j, k)`.
    #[inline]
    pub fn index(&self, i: usize, j: usize, k: usize) -> usize {
        i + self.dims[0] * (j + self.dims[1] * k)
    }

    /// World position of grid point `(i, j, k)`.
    #[inline]
    pub fn point(&self, i: usize, j: usize, k: usize) -> Vec3 {
        self.origin + self.spacing * Vec3::new(i as f32, j as f32, k as f32)
    }

    fn point_of(&self, flat: usize) -> Vec3 {
        let i = flat % self.dims[0];
        let j = (flat / self.dims[0]) % self.dims[1];
        let k = flat / (self.dims[0] * self.dims[1]);
        self.point(i, j, k)
    }
}

/// Cell corner offsets `(di, dj, dk)`, corner `c` = bits (x, y, z) of `c`.
const CORNER: [[usize; 3]; 8] = [
    [0, 0, 0],
    [1, 0, 0],
    [0, 1, 0],
    [1, 1, 0],
    [0, 0, 1],
    [1, 0, 1],
    [0, 1, 1],
    [1, 1, 1],
];

/// The six Freudenthal tetrahedra of a cell: corner 0 → one axis step → two steps → corner 7,
/// for each order of the three axes.
const TETS: [[usize; 4]; 6] = [
    [0, 1, 3, 7],
    [0, 1, 5, 7],
    [0, 2, 3, 7],
    [0, 2, 6, 7],
    [0, 4, 5, 7],
    [0, 4, 6, 7],
];

/// The level set `{f = level}` of `grid` as a triangle mesh (module doc); empty (no faces, no
/// vertices) errors, as does a field that exceeds the level on the grid's border (the surface
/// would be open there).
pub fn extract_isosurface(grid: &ScalarGrid, level: f32) -> Result<Mesh> {
    let [nx, ny, nz] = grid.dims;
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                let border =
                    i == 0 || j == 0 || k == 0 || i == nx - 1 || j == ny - 1 || k == nz - 1;
                if border && grid.values[grid.index(i, j, k)] > level {
                    return Err(Error::invalid(
                        "iso-surface",
                        format!(
                            "the field exceeds the level {level} on the grid's border at \
                             ({i}, {j}, {k}); pad the grid so the surface closes"
                        ),
                    ));
                }
            }
        }
    }
    let inside = |flat: usize| grid.values[flat] > level;
    let mut vertex_of: HashMap<(usize, usize), u32> = HashMap::new();
    let mut positions: Vec<Vec3> = Vec::new();
    let mut faces: Vec<[u32; 3]> = Vec::new();
    let mut vertex = |a: usize, b: usize, positions: &mut Vec<Vec3>| -> u32 {
        let key = (a.min(b), a.max(b));
        *vertex_of.entry(key).or_insert_with(|| {
            let (fa, fb) = (grid.values[a], grid.values[b]);
            let t = ((level - fa) / (fb - fa)).clamp(T_MIN, 1.0 - T_MIN);
            let (pa, pb) = (grid.point_of(a), grid.point_of(b));
            positions.push(pa + t * (pb - pa));
            (positions.len() - 1) as u32
        })
    };
    for k in 0..nz - 1 {
        for j in 0..ny - 1 {
            for i in 0..nx - 1 {
                let corners: [usize; 8] =
                    CORNER.map(|[di, dj, dk]| grid.index(i + di, j + dj, k + dk));
                let any_in = corners.iter().any(|&c| inside(c));
                let any_out = corners.iter().any(|&c| !inside(c));
                if !(any_in && any_out) {
                    continue;
                }
                for tet in TETS {
                    let v = tet.map(|c| corners[c]);
                    let (ins, outs): (Vec<usize>, Vec<usize>) =
                        v.into_iter().partition(|&p| inside(p));
                    let tris: Vec<[u32; 3]> = match (ins.len(), outs.len()) {
                        (1, 3) => {
                            let a = ins[0];
                            vec![[
                                vertex(a, outs[0], &mut positions),
                                vertex(a, outs[1], &mut positions),
                                vertex(a, outs[2], &mut positions),
                            ]]
                        }
                        (3, 1) => {
                            let b = outs[0];
                            vec![[
                                vertex(ins[0], b, &mut positions),
                                vertex(ins[1], b, &mut positions),
                                vertex(ins[2], b, &mut positions),
                            ]]
                        }
                        (2, 2) => {
                            // The quad (a0b0, a0b1, a1b1, a1b0) in cyclic order.
                            let q = [
                                vertex(ins[0], outs[0], &mut positions),
                                vertex(ins[0], outs[1], &mut positions),
                                vertex(ins[1], outs[1], &mut positions),
                                vertex(ins[1], outs[0], &mut positions),
                            ];
                            vec![[q[0], q[1], q[2]], [q[0], q[2], q[3]]]
                        }
                        _ => Vec::new(),
                    };
                    if tris.is_empty() {
                        continue;
                    }
                    let centre = |ps: &[usize]| {
                        ps.iter().map(|&p| grid.point_of(p)).sum::<Vec3>() / ps.len() as f32
                    };
                    let outward = centre(&outs) - centre(&ins);
                    for mut t in tris {
                        let [a, b, c] = t.map(|x| positions[x as usize]);
                        if (b - a).cross(c - a).dot(outward) < 0.0 {
                            t.swap(1, 2);
                        }
                        faces.push(t);
                    }
                }
            }
        }
    }
    if faces.is_empty() {
        return Err(Error::invalid(
            "iso-surface",
            format!("the field never exceeds the level {level}: the surface is empty"),
        ));
    }
    Mesh::new(positions, faces)
}
