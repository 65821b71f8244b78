//! [`Garment`]: a garment's rest state as host data, and [`GarmentTensors`], the same on a Burn device.
//!
//! Everything the HOOD energies (research note `anchor-hood.md` §4) need from the rest mesh is
//! precomputed here once, in f64: per-face 2-D rest frames `Dm⁻¹` (§4.1), rest areas, lumped
//! vertex areas (mass = density × area, §2.1 `get_vertex_mass`), and the hinges (interior edges
//! with their two faces) with the rest dihedral angle (§4.2).

use crate::geometry::Mesh;
use crate::{Error, Result};
use burn::tensor::{DType, Device, Int, Tensor, TensorCreationOptions, TensorData};
use glam::DVec3;
use std::collections::BTreeMap;

/// Smallest rest triangle area accepted, m². Degenerate faces have no rest frame.
pub const MIN_REST_AREA: f64 = 1e-12;

/// One interior edge with its two adjacent faces (HOOD's `f_connectivity` / `..._edges`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hinge {
    /// The shared edge `(v0, v1)`, `v0 < v1`; its direction `v1 − v0` signs the dihedral angle.
    pub edge: [u32; 2],
    /// The two faces sharing the edge, in order of appearance in the face list.
    pub faces: [u32; 2],
    /// Dihedral angle of the rest mesh, radians, `θ = atan2(ê·(n0×n1), n0·n1)`.
    pub rest_angle: f64,
}

/// A garment's rest state. Invariant (checked by [`Garment::new`]): every face has area ≥
/// [`MIN_REST_AREA`], so every rest frame is invertible.
#[derive(Debug, Clone)]
pub struct Garment {
    /// Rest (canonical) positions.
    pub rest: Vec<DVec3>,
    /// Triangles (vertex indices).
    pub faces: Vec<[u32; 3]>,
    /// Per face, the inverse of the 2×2 rest shape matrix `Dm` (row-major `[m00, m01, m10, m11]`),
    /// `Dm = [B·(X0−X2), B·(X1−X2)]` in the face's orthonormal frame `B = (b0, b1)` with
    /// `b0 = e0/|e0|`, `b1 = normalize((e0×e1)×e0)` (HOOD `edges_3d_to_2d`).
    pub dm_inv: Vec<[f64; 4]>,
    /// Per face, the rest area `½|e0×e1|`, m².
    pub face_area: Vec<f64>,
    /// Per vertex, the lumped rest area `Σ_adjacent faces A/3`, m² (mass = density × this).
    pub vertex_area: Vec<f64>,
    /// Interior edges (edges shared by two or more faces keep the first two, as HOOD).
    pub hinges: Vec<Hinge>,
}

/// Unit normal of triangle `(a, b, c)`: `normalize((b−a)×(c−a))`.
pub fn triangle_normal(a: DVec3, b: DVec3, c: DVec3) -> DVec3 {
    (b - a).cross(c - a).normalize_or_zero()
}

/// HOOD's dihedral angle `θ = atan2(ê·(n0×n1), n0·n1)` of a hinge at the given positions.
pub fn dihedral_angle(
    positions: &[DVec3],
    faces: &[[u32; 3]],
    hinge_edge: [u32; 2],
    hinge_faces: [u32; 2],
) -> f64 {
    let normal = |f: u32| {
        let [a, b, c] = faces[f as usize];
        triangle_normal(
            positions[a as usize],
            positions[b as usize],
            positions[c as usize],
        )
    };
    let n0 = normal(hinge_faces[0]);
    let n1 = normal(hinge_faces[1]);
    let e =
        (positions[hinge_edge[1] as usize] - positions[hinge_edge[0] as usize]).normalize_or_zero();
    e.dot(n0.cross(n1)).atan2(n0.dot(n1))
}

impl Garment {
    /// The rest state of `rest`. Errors on faces with (near) zero area.
    pub fn new(rest: &Mesh) -> Result<Self> {
        let positions: Vec<DVec3> = rest.positions.iter().map(|p| p.as_dvec3()).collect();
        Self::from_f64(positions, rest.faces.clone())
    }

    /// Like [`Garment::new`] from f64 positions (indices are checked here too).
    pub fn from_f64(rest: Vec<DVec3>, faces: Vec<[u32; 3]>) -> Result<Self> {
        let n = rest.len();
        if faces.is_empty() {
            return Err(Error::invalid("garment", "the rest mesh has no faces"));
        }
        if let Some(i) = rest.iter().position(|p| !p.is_finite()) {
            return Err(Error::invalid(
                "garment rest positions",
                format!("vertex {i} is not finite"),
            ));
        }
        let mut dm_inv = Vec::with_capacity(faces.len());
        let mut face_area = Vec::with_capacity(faces.len());
        let mut vertex_area = vec![0.0; n];
        for (fi, f) in faces.iter().enumerate() {
            if f.iter().any(|&v| v as usize >= n) {
                return Err(Error::invalid(
                    "garment faces",
                    format!("face {fi} = {f:?} indexes past the {n} vertices"),
                ));
            }
            let [x0, x1, x2] = f.map(|v| rest[v as usize]);
            let e0 = x0 - x2;
            let e1 = x1 - x2;
            let cross = e0.cross(e1);
            let area = 0.5 * cross.length();
            if area.is_nan() || area < MIN_REST_AREA {
                return Err(Error::invalid(
                    "garment faces",
                    format!(
                        "face {fi} = {f:?} has rest area {area:e} m² (degenerate; need ≥ {MIN_REST_AREA:e})"
                    ),
                ));
            }
            let b0 = e0.normalize();
            let b1 = cross.cross(e0).normalize();
            // Dm columns are the 2-D rest edges.
            let (m00, m01, m10, m11) = (e0.dot(b0), e1.dot(b0), e0.dot(b1), e1.dot(b1));
            let det = m00 * m11 - m01 * m10;
            dm_inv.push([m11 / det, -m01 / det, -m10 / det, m00 / det]);
            face_area.push(area);
            for &v in f {
                vertex_area[v as usize] += area / 3.0;
            }
        }
        let hinges = build_hinges(&rest, &faces);
        Ok(Self {
            rest,
            faces,
            dm_inv,
            face_area,
            vertex_area,
            hinges,
        })
    }

    pub fn vertex_count(&self) -> usize {
        self.rest.len()
    }

    pub fn face_count(&self) -> usize {
        self.faces.len()
    }

    /// Lumped vertex masses `m_i = density · Σ A_adj / 3`, kg.
    pub fn vertex_masses(&self, density: f64) -> Vec<f64> {
        self.vertex_area.iter().map(|a| a * density).collect()
    }

    /// The rest data as tensors on `device` with float dtype `dtype` (F32 or F64).
    pub fn tensors(&self, device: &Device, dtype: DType) -> GarmentTensors {
        let opts = TensorCreationOptions::new(device.clone()).with_dtype(dtype);
        let nf = self.faces.len();
        let nh = self.hinges.len();
        let corner = |k: usize| int1(self.faces.iter().map(|f| f[k] as i64).collect(), device);
        let dm: Vec<f64> = self.dm_inv.iter().flatten().copied().collect();
        let hinge_area: Vec<f64> = self
            .hinges
            .iter()
            .map(|h| self.face_area[h.faces[0] as usize] + self.face_area[h.faces[1] as usize])
            .collect();
        GarmentTensors {
            face_corners: [corner(0), corner(1), corner(2)],
            dm_inv: Tensor::from_data(TensorData::new(dm, [nf, 4]), opts.clone()),
            face_area: Tensor::from_data(
                TensorData::new(self.face_area.clone(), [nf, 1]),
                opts.clone(),
            ),
            vertex_area: Tensor::from_data(
                TensorData::new(self.vertex_area.clone(), [self.rest.len(), 1]),
                opts.clone(),
            ),
            hinge_edge: [
                int1(
                    self.hinges.iter().map(|h| h.edge[0] as i64).collect(),
                    device,
                ),
                int1(
                    self.hinges.iter().map(|h| h.edge[1] as i64).collect(),
                    device,
                ),
            ],
            hinge_faces: [
                int1(
                    self.hinges.iter().map(|h| h.faces[0] as i64).collect(),
                    device,
                ),
                int1(
                    self.hinges.iter().map(|h| h.faces[1] as i64).collect(),
                    device,
                ),
            ],
            hinge_rest_cos: Tensor::from_data(
                TensorData::new(
                    self.hinges
                        .iter()
                        .map(|h| h.rest_angle.cos())
                        .collect::<Vec<_>>(),
                    [nh, 1],
                ),
                opts.clone(),
            ),
            hinge_rest_sin: Tensor::from_data(
                TensorData::new(
                    self.hinges
                        .iter()
                        .map(|h| h.rest_angle.sin())
                        .collect::<Vec<_>>(),
                    [nh, 1],
                ),
                opts.clone(),
            ),
            hinge_area: Tensor::from_data(TensorData::new(hinge_area, [nh, 1]), opts),
            vertex_count: self.rest.len(),
            dtype,
        }
    }
}

fn int1(v: Vec<i64>, device: &Device) -> Tensor<1, Int> {
    let n = v.len();
    Tensor::from_data(TensorData::new(v, [n]), device)
}

/// Interior edges in ascending `(v0, v1)` order with the first two faces of each.
fn build_hinges(rest: &[DVec3], faces: &[[u32; 3]]) -> Vec<Hinge> {
    let mut edge_faces: BTreeMap<(u32, u32), Vec<u32>> = BTreeMap::new();
    for (fi, f) in faces.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (f[k], f[(k + 1) % 3]);
            edge_faces
                .entry((a.min(b), a.max(b)))
                .or_default()
                .push(fi as u32);
        }
    }
    edge_faces
        .into_iter()
        .filter(|(_, fs)| fs.len() >= 2)
        .map(|((a, b), fs)| {
            let edge = [a, b];
            let hinge_faces = [fs[0], fs[1]];
            Hinge {
                edge,
                faces: hinge_faces,
                rest_angle: dihedral_angle(rest, faces, edge, hinge_faces),
            }
        })
        .collect()
}

/// [`Garment`] on a device: index tensors and per-face / per-hinge / per-vertex rest data.
/// Float tensors are column vectors (`[n, 1]`) so they broadcast against `[n, 3]` positions.
#[derive(Debug, Clone)]
pub struct GarmentTensors {
    /// Corner `k` of every face, `[F]`.
    pub face_corners: [Tensor<1, Int>; 3],
    /// `Dm⁻¹` row-major, `[F, 4]`.
    pub dm_inv: Tensor<2>,
    /// Rest face areas, `[F, 1]`.
    pub face_area: Tensor<2>,
    /// Lumped rest vertex areas, `[V, 1]`.
    pub vertex_area: Tensor<2>,
    /// Hinge edge endpoints `v0`, `v1`, `[H]` each.
    pub hinge_edge: [Tensor<1, Int>; 2],
    /// Hinge faces `f0`, `f1`, `[H]` each.
    pub hinge_faces: [Tensor<1, Int>; 2],
    /// `cos θ₀` and `sin θ₀` of the rest dihedral angles, `[H, 1]` each.
    pub hinge_rest_cos: Tensor<2>,
    pub hinge_rest_sin: Tensor<2>,
    /// `A0 + A1` (rest areas of the two hinge faces), `[H, 1]`.
    pub hinge_area: Tensor<2>,
    /// Number of garment vertices.
    pub vertex_count: usize,
    /// Float dtype of every float tensor here.
    pub dtype: DType,
}

impl GarmentTensors {
    /// Number of hinges.
    pub fn hinge_count(&self) -> usize {
        self.hinge_area.dims()[0]
    }
}
