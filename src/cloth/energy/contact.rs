//! Cloth-to-body correspondence for the collision and friction energies.
//!
//! HOOD pairs each cloth vertex with the nearest body **face centroid** (research note §4.5). pica
//! pairs it with the **closest point on the body surface** (a face index and barycentric
//! coordinates), found on the host at the start of the step (cloth `x(t)`, body `y(t)`) and held
//! fixed while `x(t+1)` is optimised or differentiated, as HOOD holds its centroid index fixed.
//! The query is pluggable: [`Correspondence::from_bvh`] uses `pica::geometry::TriangleBvh` (f32
//! tree, the fast path), [`Correspondence::from_parts`] accepts any face + barycentrics,
//! [`Correspondence::closest_points`] is an exact f64 brute-force search (the reference, parallel
//! over cloth vertices), and [`Correspondence::nearest_centroids`] reproduces HOOD exactly.

use super::{dot_rows, rows, unit_rows};
use crate::geometry::TriangleBvh;
use crate::{Error, Result};
use burn::tensor::{DType, Device, Int, Tensor, TensorCreationOptions, TensorData};
use glam::{DVec3, Vec3};
use rayon::prelude::*;

/// Closest point to `p` on triangle `(a, b, c)` as barycentric weights `[wa, wb, wc]` (sum 1, each
/// ≥ 0), by Voronoi-region classification (Ericson, *Real-Time Collision Detection*, §5.1.5).
pub fn closest_point_on_triangle(p: DVec3, a: DVec3, b: DVec3, c: DVec3) -> [f64; 3] {
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = ab.dot(ap);
    let d2 = ac.dot(ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return [1.0, 0.0, 0.0];
    }
    let bp = p - b;
    let d3 = ab.dot(bp);
    let d4 = ac.dot(bp);
    if d3 >= 0.0 && d4 <= d3 {
        return [0.0, 1.0, 0.0];
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return [1.0 - v, v, 0.0];
    }
    let cp = p - c;
    let d5 = ab.dot(cp);
    let d6 = ac.dot(cp);
    if d6 >= 0.0 && d5 <= d6 {
        return [0.0, 0.0, 1.0];
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return [1.0 - w, 0.0, w];
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return [0.0, 1.0 - w, w];
    }
    let denom = 1.0 / (va + vb + vc);
    let v = vb * denom;
    let w = vc * denom;
    [1.0 - v - w, v, w]
}

/// A body surface: positions and triangles (one frame).
#[derive(Debug, Clone, Copy)]
pub struct BodySurface<'a> {
    pub positions: &'a [DVec3],
    pub faces: &'a [[u32; 3]],
}

impl<'a> BodySurface<'a> {
    /// Checks indices and that there is at least one face.
    pub fn new(positions: &'a [DVec3], faces: &'a [[u32; 3]]) -> Result<Self> {
        if faces.is_empty() {
            return Err(Error::invalid("body surface", "no faces"));
        }
        let n = positions.len();
        if let Some((fi, f)) = faces
            .iter()
            .enumerate()
            .find(|(_, f)| f.iter().any(|&v| v as usize >= n))
        {
            return Err(Error::invalid(
                "body faces",
                format!("face {fi} = {f:?} indexes past the {n} vertices"),
            ));
        }
        Ok(Self { positions, faces })
    }

    fn triangle(&self, f: usize) -> [DVec3; 3] {
        self.faces[f].map(|v| self.positions[v as usize])
    }

    /// The point with barycentrics `w` on face `f`.
    pub fn point(&self, f: usize, w: [f64; 3]) -> DVec3 {
        let [a, b, c] = self.triangle(f);
        a * w[0] + b * w[1] + c * w[2]
    }

    /// Unit normal of face `f`, `normalize((b − a) × (c − a))` (outward for counter-clockwise faces).
    pub fn normal(&self, f: usize) -> DVec3 {
        let [a, b, c] = self.triangle(f);
        (b - a).cross(c - a).normalize_or_zero()
    }
}

/// Per cloth vertex: the body face it is paired with, barycentrics on it, and the (unsigned)
/// distance at query time.
#[derive(Debug, Clone, PartialEq)]
pub struct Correspondence {
    pub face: Vec<u32>,
    pub bary: Vec<[f64; 3]>,
    pub distance: Vec<f64>,
}

impl Correspondence {
    /// From any query's result (`face.len() == bary.len() == distance.len()`).
    pub fn from_parts(face: Vec<u32>, bary: Vec<[f64; 3]>, distance: Vec<f64>) -> Result<Self> {
        if face.len() != bary.len() || face.len() != distance.len() {
            return Err(Error::invalid(
                "correspondence",
                format!(
                    "face ({}), bary ({}) and distance ({}) lengths differ",
                    face.len(),
                    bary.len(),
                    distance.len()
                ),
            ));
        }
        Ok(Self {
            face,
            bary,
            distance,
        })
    }

    /// Exact closest point on the body surface for each of `points` (brute force over faces).
    pub fn closest_points(points: &[DVec3], body: BodySurface<'_>) -> Self {
        let found: Vec<(u32, [f64; 3], f64)> = points
            .par_iter()
            .map(|&p| {
                let mut best = (0u32, [1.0, 0.0, 0.0], f64::INFINITY);
                for f in 0..body.faces.len() {
                    let [a, b, c] = body.triangle(f);
                    let w = closest_point_on_triangle(p, a, b, c);
                    let d2 = (a * w[0] + b * w[1] + c * w[2] - p).length_squared();
                    if d2 < best.2 {
                        best = (f as u32, w, d2);
                    }
                }
                (best.0, best.1, best.2.sqrt())
            })
            .collect();
        Self::unzip(found)
    }

    /// Closest points from a BVH over the body at the query frame (built or refitted to the
    /// same positions as `body`). The BVH works in f32; distances are recomputed in f64 from
    /// the returned face and barycentrics.
    pub fn from_bvh(points: &[DVec3], bvh: &TriangleBvh, body: BodySurface<'_>) -> Result<Self> {
        if bvh.face_count() != body.faces.len() {
            return Err(Error::invalid(
                "correspondence BVH",
                format!(
                    "the tree has {} faces, the body {}",
                    bvh.face_count(),
                    body.faces.len()
                ),
            ));
        }
        let queries: Vec<Vec3> = points.iter().map(|p| p.as_vec3()).collect();
        let found = bvh
            .closest_points(&queries)?
            .into_iter()
            .zip(points)
            .map(|(c, &p)| {
                let w = c.bary.map(f64::from);
                let f = c.face;
                (f, w, (body.point(f as usize, w) - p).length())
            })
            .collect();
        Ok(Self::unzip(found))
    }

    /// HOOD's correspondence: the nearest body face centroid (barycentrics ⅓, ⅓, ⅓).
    pub fn nearest_centroids(points: &[DVec3], body: BodySurface<'_>) -> Self {
        let centroids: Vec<DVec3> = (0..body.faces.len())
            .map(|f| body.point(f, [1.0 / 3.0; 3]))
            .collect();
        let found: Vec<(u32, [f64; 3], f64)> = points
            .par_iter()
            .map(|&p| {
                let (f, d2) = centroids
                    .iter()
                    .enumerate()
                    .map(|(f, c)| (f, (*c - p).length_squared()))
                    .fold((0, f64::INFINITY), |a, b| if b.1 < a.1 { b } else { a });
                (f as u32, [1.0 / 3.0; 3], d2.sqrt())
            })
            .collect();
        Self::unzip(found)
    }

    fn unzip(found: Vec<(u32, [f64; 3], f64)>) -> Self {
        let mut out = Self {
            face: Vec::with_capacity(found.len()),
            bary: Vec::with_capacity(found.len()),
            distance: Vec::with_capacity(found.len()),
        };
        for (f, w, d) in found {
            out.face.push(f);
            out.bary.push(w);
            out.distance.push(d);
        }
        out
    }

    pub fn len(&self) -> usize {
        self.face.len()
    }

    pub fn is_empty(&self) -> bool {
        self.face.is_empty()
    }

    /// Signed distances `(p − c)·n` of `points` to their paired points `c` on `body`, along the
    /// paired face's unit normal (positive outside for outward normals).
    pub fn signed_distances(&self, points: &[DVec3], body: BodySurface<'_>) -> Vec<f64> {
        points
            .iter()
            .enumerate()
            .map(|(i, &p)| {
                let f = self.face[i] as usize;
                (p - body.point(f, self.bary[i])).dot(body.normal(f))
            })
            .collect()
    }

    /// The correspondence on a device. `friction_radius`: vertices whose query-time distance is
    /// below it get friction (mask 1), the others none (mask 0).
    pub fn tensors(
        &self,
        body_faces: &[[u32; 3]],
        friction_radius: f64,
        device: &Device,
        dtype: DType,
    ) -> Result<ContactTensors> {
        let n = self.len();
        if let Some(i) = self
            .face
            .iter()
            .position(|&f| f as usize >= body_faces.len())
        {
            return Err(Error::invalid(
                "correspondence",
                format!(
                    "cloth vertex {i} pairs with body face {} of {}",
                    self.face[i],
                    body_faces.len()
                ),
            ));
        }
        let opts = TensorCreationOptions::new(device.clone()).with_dtype(dtype);
        let corner = |k: usize| -> Tensor<1, Int> {
            let v: Vec<i64> = self
                .face
                .iter()
                .map(|&f| body_faces[f as usize][k] as i64)
                .collect();
            Tensor::from_data(TensorData::new(v, [n]), device)
        };
        let bary: Vec<f64> = self.bary.iter().flatten().copied().collect();
        let mask: Vec<f64> = self
            .distance
            .iter()
            .map(|&d| if d < friction_radius { 1.0 } else { 0.0 })
            .collect();
        Ok(ContactTensors {
            corners: [corner(0), corner(1), corner(2)],
            bary: Tensor::from_data(TensorData::new(bary, [n, 3]), opts.clone()),
            friction_mask: Tensor::from_data(TensorData::new(mask, [n, 1]), opts),
        })
    }
}

/// [`Correspondence`] on a device: per cloth vertex the three body vertex indices of its paired
/// face (`[V]` each), the barycentrics (`[V, 3]`) and the friction mask (`[V, 1]`, 0 or 1).
#[derive(Debug, Clone)]
pub struct ContactTensors {
    pub corners: [Tensor<1, Int>; 3],
    pub bary: Tensor<2>,
    pub friction_mask: Tensor<2>,
}

impl ContactTensors {
    /// Paired points `c = Σ_k w_k y[corner_k]` on the body at positions `y` (`[Vb, 3]`), `[V, 3]`.
    pub fn points(&self, y: &Tensor<2>) -> Tensor<2> {
        let n = self.bary.dims()[0];
        let w = |k: usize| self.bary.clone().slice([0..n, k..k + 1]);
        rows(y, &self.corners[0]) * w(0)
            + rows(y, &self.corners[1]) * w(1)
            + rows(y, &self.corners[2]) * w(2)
    }

    /// Unit normals of the paired faces at body positions `y`, `[V, 3]`.
    pub fn normals(&self, y: &Tensor<2>) -> Tensor<2> {
        let a = rows(y, &self.corners[0]);
        let n = (rows(y, &self.corners[1]) - a.clone()).cross(rows(y, &self.corners[2]) - a, 1);
        unit_rows(n)
    }

    /// Signed distances `(x − c)·n` of cloth positions `x` at body positions `y`, `[V, 1]`.
    pub fn signed_distances(&self, x: &Tensor<2>, y: &Tensor<2>) -> Tensor<2> {
        dot_rows(&(x.clone() - self.points(y)), &self.normals(y))
    }
}
