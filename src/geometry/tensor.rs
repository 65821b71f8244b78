//! Differentiable Burn-tensor versions of the per-face quantities the avatar needs, so autodiff
//! reaches the mesh vertices: face normals, GaMeS frames and lengths (PICA §3.1), and
//! mesh-anchored points `x = Σ_j b_j p_j + δ n` (PICA eq. 1). Each matches its host counterpart
//! ([`face_normals`](super::face_normals), [`face_frames`](super::face_frames),
//! [`FaceSamples::positions`](super::FaceSamples::positions)).

use crate::{Error, Result};
use burn::tensor::{Device, Int, Tensor, TensorData};
use glam::Vec3;

/// Squared-length floor inside the normalisations, `|v| ≈ sqrt(|v|² + EPS²)`, which keeps
/// gradients finite on degenerate faces (a face of area 1e-8 m² is still exact to 1e-6).
const EPS_SQ: f32 = 1e-20;

/// A mesh's face corners as three index tensors, `corner[k][f] = faces[f][k]`.
#[derive(Debug, Clone)]
pub struct FaceIndex {
    corner: [Tensor<1, Int>; 3],
    /// `flat[3 f + k] = faces[f][k]`, `[3F]`.
    flat: Tensor<1, Int>,
    faces: usize,
    /// `1 + the largest vertex index` (0 without faces): positions need at least this many rows.
    min_vertices: usize,
}

impl FaceIndex {
    pub fn new(faces: &[[u32; 3]], device: &Device) -> Self {
        let corner = std::array::from_fn(|k| {
            let idx: Vec<i64> = faces.iter().map(|f| f[k] as i64).collect();
            Tensor::from_data(TensorData::new(idx, [faces.len()]), device)
        });
        let flat: Vec<i64> = faces.iter().flatten().map(|&v| v as i64).collect();
        Self {
            corner,
            flat: Tensor::from_data(TensorData::new(flat, [3 * faces.len()]), device),
            faces: faces.len(),
            min_vertices: faces
                .iter()
                .flatten()
                .map(|&v| v as usize + 1)
                .max()
                .unwrap_or(0),
        }
    }

    pub fn face_count(&self) -> usize {
        self.faces
    }

    /// The corner indices face-major, `flat[3 f + k] = faces[f][k]` (`[3F]`).
    pub fn flat(&self) -> &Tensor<1, Int> {
        &self.flat
    }

    /// Errors when `positions` is not `[V, 3]` with every face index below `V`.
    pub fn check_positions(&self, positions: &Tensor<2>) -> Result<()> {
        let [v, c] = positions.dims();
        if c != 3 || v < self.min_vertices {
            return Err(Error::invalid(
                "mesh position tensor",
                format!(
                    "expected [V ≥ {}, 3] for these faces, got [{v}, {c}]",
                    self.min_vertices
                ),
            ));
        }
        Ok(())
    }

    /// The corner positions `(p1, p2, p3)`, each `[F, 3]`, of `positions` `[V, 3]`; errors when
    /// `positions` is not `[V, 3]` with every face index below `V`.
    pub fn corners(&self, positions: &Tensor<2>) -> Result<[Tensor<2>; 3]> {
        self.check_positions(positions)?;
        Ok(std::array::from_fn(|k| {
            positions.clone().select(0, self.corner[k].clone())
        }))
    }
}

/// `[V, 3]` tensor of points.
pub fn points_tensor(points: &[Vec3], device: &Device) -> Tensor<2> {
    let flat: Vec<f32> = points.iter().flat_map(|p| p.to_array()).collect();
    Tensor::from_data(TensorData::new(flat, [points.len(), 3]), device)
}

/// Points from a `[N, 3]` tensor.
pub fn tensor_points(t: Tensor<2>) -> Result<Vec<Vec3>> {
    let [_, c] = t.dims();
    if c != 3 {
        return Err(Error::invalid(
            "point tensor",
            format!("expected [N, 3], got [_, {c}]"),
        ));
    }
    let v: Vec<f32> = t
        .into_data()
        .try_into_vec_as::<f32>()
        .map_err(|e| Error::invalid("point tensor", format!("{e:?}")))?;
    Ok(v.chunks_exact(3)
        .map(|c| Vec3::new(c[0], c[1], c[2]))
        .collect())
}

/// `v / sqrt(|v|² + ε²)` row-wise for `[N, 3]`, and the length `sqrt(|v|² + ε²)` as `[N, 1]`.
pub(crate) fn normalize_rows(v: Tensor<2>) -> (Tensor<2>, Tensor<2>) {
    let len = (v.clone() * v.clone()).sum_dim(1).add_scalar(EPS_SQ).sqrt();
    (v / len.clone(), len)
}

/// Unit face normals `n = (p2 − p1) × (p3 − p1) / |…|`, `[F, 3]`.
pub fn face_normals_tensor(positions: &Tensor<2>, index: &FaceIndex) -> Result<Tensor<2>> {
    let [p1, p2, p3] = index.corners(positions)?;
    Ok(normalize_rows((p2 - p1.clone()).cross(p3 - p1, 1)).0)
}

/// GaMeS frames on tensors.
#[derive(Debug, Clone)]
pub struct FrameTensors {
    /// `[F, 3, 3]`, columns `r1 = n`, `r2 = (p1 − c)/|p1 − c|`, `r3 = r1 × r2`
    /// (`rotation[f, i, k] = r_k[i]`).
    pub rotation: Tensor<3>,
    /// Face centres `c = (p1 + p2 + p3)/3`, `[F, 3]`.
    pub centre: Tensor<2>,
    /// `[|p1 − c|, |p2 − c|]` per face, `[F, 2]`.
    pub lengths: Tensor<2>,
    /// Unit face normals (`r1`), `[F, 3]`.
    pub normal: Tensor<2>,
}

/// GaMeS face frames (see [`FaceFrame`](super::FaceFrame)), differentiable in `positions`.
pub fn face_frames_tensor(positions: &Tensor<2>, index: &FaceIndex) -> Result<FrameTensors> {
    let [p1, p2, p3] = index.corners(positions)?;
    let centre = (p1.clone() + p2.clone() + p3.clone()).div_scalar(3.0);
    let (r1, _) = normalize_rows((p2.clone() - p1.clone()).cross(p3 - p1.clone(), 1));
    let (r2, l1) = normalize_rows(p1 - centre.clone());
    let (_, l2) = normalize_rows(p2 - centre.clone());
    let r3 = r1.clone().cross(r2.clone(), 1);
    Ok(FrameTensors {
        rotation: Tensor::stack(vec![r1.clone(), r2, r3], 2),
        centre,
        lengths: Tensor::cat(vec![l1, l2], 1),
        normal: r1,
    })
}

/// Mesh-anchored points `x = Σ_j b_j p_j + δ n` (PICA eq. 1): `faces` `[N]` face ids, `bary`
/// `[N, 3]`, `offset` `[N, 1]` normal offsets δ (or none), on the mesh `positions` `[V, 3]`.
/// Errors on mismatched shapes (face ids are not range-checked on the device; build them from
/// [`FaceSamples`](super::FaceSamples) of the same mesh).
pub fn anchored_points_tensor(
    positions: &Tensor<2>,
    index: &FaceIndex,
    faces: Tensor<1, Int>,
    bary: Tensor<2>,
    offset: Option<Tensor<2>>,
) -> Result<Tensor<2>> {
    let [p1, p2, p3] = index.corners(positions)?;
    let [n] = faces.dims();
    let shape_err = |what: &str, got: Vec<usize>, want: [usize; 2]| {
        Error::invalid(
            "anchored points",
            format!("{what} must be {want:?}, got {got:?}"),
        )
    };
    if bary.dims() != [n, 3] {
        return Err(shape_err("barycentrics", bary.dims().to_vec(), [n, 3]));
    }
    if let Some(o) = &offset
        && o.dims() != [n, 1]
    {
        return Err(shape_err("offsets", o.dims().to_vec(), [n, 1]));
    }
    let pick = |t: Tensor<2>| t.select(0, faces.clone());
    let b = |k: usize| bary.clone().narrow(1, k, 1);
    let mut x = pick(p1.clone()) * b(0) + pick(p2.clone()) * b(1) + pick(p3.clone()) * b(2);
    if let Some(delta) = offset {
        let normal = normalize_rows((p2 - p1.clone()).cross(p3 - p1, 1)).0;
        x = x + pick(normal) * delta;
    }
    Ok(x)
}
