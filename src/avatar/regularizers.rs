//! Geometry regularisers of PICA's `L_geo` (§3.3), differentiable on Burn tensors.
//!
//! * Laplacian: `mean_i ‖(L u)_i‖²` of the offsets `u = p − p⁰` from the initial canonical
//!   mesh (so the template's own detail is not smoothed away, only the learned change), with the
//!   uniform or the row-normalised cotangent Laplacian of the initial mesh.
//! * Normal consistency: `mean over interior edges (1 − n_a · n_b)` of the two adjacent unit face
//!   normals (PyTorch3D's `mesh_normal_consistency`, Luan et al. 2021).
//! * Collision: `mean_i max(ε − d_i, 0)^k` over clothing vertices (PICA: `k = 3`) with the
//!   signed distance `d_i = (v_i − c_i) · n_i` to a body point `c_i` paired on the host without
//!   gradients each call ([`CollisionPairing`]): PICA's nearest posed body vertex with its
//!   area-weighted unit vertex normal, or the closest point on the posed body surface with its
//!   face's unit normal (the distance `pica eval`'s inside fraction counts).
//! * Distance: `mean ‖p_body − p⁰_body‖²` plus the body-parameter drift
//!   ([`super::FrameParams::distance`]).
//! * Edge strain (pica's addition, not in PICA): `mean_e ε_e²` over the clothing mesh's edges
//!   of the engineering strain `ε_e = ‖x_a − x_b‖ / L_e − 1` of the posed clothing against
//!   fixed rest lengths `L_e` ([`StrainRest`]; an as-rigid-as-possible edge term; cloth
//!   stretches a few per cent at most). The skinned reconstruction otherwise stretches and
//!   compresses its edges by 10–30%, which no cloth simulator reproduces (issue #14); the term
//!   keeps the trained motion cloth-like so that the material fit and the physics start from a
//!   state the simulator can explain.

use crate::geometry::{
    CsrMatrix, FaceIndex, Mesh, PointTree, TriangleBvh, cotangent_laplacian, normalize_rows,
    tensor_points, uniform_laplacian,
};
use crate::{Error, Result};
use burn::tensor::{Device, IndexingUpdateOp, Int, Tensor, TensorData};

/// The regulariser values of one frame, each `[1]`.
#[derive(Debug, Clone)]
pub struct Regularizers {
    pub laplacian: Tensor<1>,
    pub normal: Tensor<1>,
    pub collision: Tensor<1>,
    pub distance: Tensor<1>,
    /// The clothing's edge strain (0 without a clothing layer).
    pub strain: Tensor<1>,
}

fn int_tensor(v: &[u32], device: &Device) -> Tensor<1, Int> {
    let data: Vec<i64> = v.iter().map(|&x| x as i64).collect();
    Tensor::from_data(TensorData::new(data, [v.len()]), device)
}

/// A sparse `V × V` operator as COO tensors: `(L x)_i = Σ_k w_k x_{col_k}` over `row_k = i`.
#[derive(Debug, Clone)]
pub struct LaplacianOperator {
    rows: Tensor<1, Int>,
    cols: Tensor<1, Int>,
    /// `[nnz, 1]`.
    weights: Tensor<2>,
    vertices: usize,
}

impl LaplacianOperator {
    fn from_csr(m: &CsrMatrix, normalise: bool, device: &Device) -> Self {
        let (mut r, mut c, mut w) = (Vec::new(), Vec::new(), Vec::new());
        for i in 0..m.rows() {
            let (cols, vals) = m.row(i);
            // Off-diagonal magnitude of the row (the uniform operator's rows already sum to 1).
            let scale: f32 = cols
                .iter()
                .zip(vals)
                .filter(|(j, _)| **j as usize != i)
                .map(|(_, v)| v.abs())
                .sum();
            if scale <= 0.0 {
                continue;
            }
            for (&j, &v) in cols.iter().zip(vals) {
                r.push(i as u32);
                c.push(j);
                w.push(if normalise { v / scale } else { v });
            }
        }
        let nnz = w.len();
        Self {
            rows: int_tensor(&r, device),
            cols: int_tensor(&c, device),
            weights: Tensor::from_data(TensorData::new(w, [nnz, 1]), device),
            vertices: m.rows(),
        }
    }

    /// `(L x)_i = (1/d_i) Σ_{j∈N(i)} x_j − x_i`.
    pub fn uniform(mesh: &Mesh, device: &Device) -> Result<Self> {
        Ok(Self::from_csr(&uniform_laplacian(mesh)?, false, device))
    }

    /// `(L x)_i = Σ_j w_ij (x_j − x_i) / Σ_j |w_ij|` with the cotangent weights of `mesh`.
    pub fn cotangent(mesh: &Mesh, device: &Device) -> Result<Self> {
        Ok(Self::from_csr(&cotangent_laplacian(mesh)?, true, device))
    }

    /// `L x` for `x [V, 3]`.
    pub fn apply(&self, x: Tensor<2>) -> Result<Tensor<2>> {
        if x.dims() != [self.vertices, 3] {
            return Err(Error::invalid(
                "Laplacian input",
                format!("expected [{}, 3], got {:?}", self.vertices, x.dims()),
            ));
        }
        let gathered = x.clone().select(0, self.cols.clone()) * self.weights.clone();
        Ok(x.zeros_like()
            .select_assign(0, self.rows.clone(), gathered, IndexingUpdateOp::Add))
    }

    /// `mean_i ‖(L x)_i‖²`, `[1]`.
    pub fn loss(&self, x: Tensor<2>) -> Result<Tensor<1>> {
        Ok(self.apply(x)?.powi_scalar(2).sum_dim(1).mean())
    }
}

/// The face pairs of a mesh's interior edges.
#[derive(Debug, Clone)]
pub struct HingePairs {
    a: Tensor<1, Int>,
    b: Tensor<1, Int>,
    count: usize,
}

impl HingePairs {
    pub fn new(mesh: &Mesh, device: &Device) -> Self {
        let hinges = mesh.hinges();
        let a: Vec<u32> = hinges.iter().map(|h| h.faces[0]).collect();
        let b: Vec<u32> = hinges.iter().map(|h| h.faces[1]).collect();
        Self {
            a: int_tensor(&a, device),
            b: int_tensor(&b, device),
            count: hinges.len(),
        }
    }

    pub fn len(&self) -> usize {
        self.count
    }

    pub fn is_empty(&self) -> bool {
        self.count == 0
    }

    /// `mean (1 − n_a · n_b)` over interior edges (0 without any), `[1]`.
    pub fn normal_consistency(
        &self,
        positions: &Tensor<2>,
        index: &FaceIndex,
    ) -> Result<Tensor<1>> {
        if self.count == 0 {
            return Ok(Tensor::zeros([1], &positions.device()));
        }
        let n = crate::geometry::face_normals_tensor(positions, index)?;
        let cos = (n.clone().select(0, self.a.clone()) * n.select(0, self.b.clone())).sum_dim(1);
        Ok(cos.neg().add_scalar(1.0).mean())
    }
}

/// Which shape gives the clothing's edge-strain term its rest lengths (`avatar.strain_rest`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum StrainRest {
    /// The initial canonical clothing mesh. For a cut from a clothed template this is the
    /// template unposed by inverse LBS, which already strains its edges against the garment
    /// (a skirt's front and back pulled apart between the legs).
    Canonical,
    /// The initial clothing posed at the first training frame (the clothed template's own frame
    /// by default, where the posed clothing is the reconstructed garment itself).
    #[default]
    FirstFrame,
}

/// The edge-strain term of a fixed-topology mesh: its unique edges as index tensors and their
/// rest lengths, those of the mesh it is built from (fixed, so the rest does not drift with the
/// trained vertices).
#[derive(Debug, Clone)]
pub struct EdgeStrain {
    a: Tensor<1, Int>,
    b: Tensor<1, Int>,
    /// `[E, 1]`, each at least [`Self::MIN_REST`].
    rest: Tensor<2>,
    count: usize,
    vertices: usize,
}

impl EdgeStrain {
    /// The shortest rest length an edge counts with (m): a degenerate edge of the template
    /// would otherwise divide by zero.
    pub const MIN_REST: f32 = 1e-6;

    pub fn new(mesh: &Mesh, device: &Device) -> Self {
        let edges = crate::geometry::unique_edges(mesh);
        let a: Vec<u32> = edges.iter().map(|e| e[0]).collect();
        let b: Vec<u32> = edges.iter().map(|e| e[1]).collect();
        let rest: Vec<f32> = edges
            .iter()
            .map(|&[i, j]| {
                (mesh.positions[i as usize] - mesh.positions[j as usize])
                    .length()
                    .max(Self::MIN_REST)
            })
            .collect();
        Self {
            a: int_tensor(&a, device),
            b: int_tensor(&b, device),
            rest: Tensor::from_data(TensorData::new(rest, [edges.len(), 1]), device),
            count: edges.len(),
            vertices: mesh.vertex_count(),
        }
    }

    /// The number of edges.
    pub fn len(&self) -> usize {
        self.count
    }

    pub fn is_empty(&self) -> bool {
        self.count == 0
    }

    /// `mean_e ε_e²` with the engineering strain `ε_e = ‖x_a − x_b‖ / L_e − 1` of
    /// `positions [V, 3]` against the rest lengths `L_e`, `[1]` (0 without edges). Quadratic in
    /// the stretch both ways (a Green strain would penalise stretch quartically and
    /// compression hardly at all, and a few edges torn between the legs would set the whole
    /// gradient); `‖·‖` is floored at 10⁻¹⁰ so a collapsed edge keeps a finite gradient.
    pub fn loss(&self, positions: Tensor<2>) -> Result<Tensor<1>> {
        if positions.dims() != [self.vertices, 3] {
            return Err(Error::invalid(
                "edge strain positions",
                format!(
                    "expected [{}, 3], got {:?}",
                    self.vertices,
                    positions.dims()
                ),
            ));
        }
        if self.count == 0 {
            return Ok(Tensor::zeros([1], &positions.device()));
        }
        let length = (positions.clone().select(0, self.a.clone())
            - positions.select(0, self.b.clone()))
        .powi_scalar(2)
        .sum_dim(1)
        .add_scalar(1e-20)
        .sqrt();
        Ok((length / self.rest.clone())
            .sub_scalar(1.0)
            .powi_scalar(2)
            .mean())
    }
}

/// Area-weighted unit vertex normals of a fixed-topology mesh (differentiable).
#[derive(Debug, Clone)]
pub struct VertexNormals {
    index: FaceIndex,
    corner: [Tensor<1, Int>; 3],
    faces: Vec<[u32; 3]>,
}

impl VertexNormals {
    pub fn new(faces: &[[u32; 3]], device: &Device) -> Self {
        Self {
            index: FaceIndex::new(faces, device),
            corner: std::array::from_fn(|k| {
                int_tensor(&faces.iter().map(|f| f[k]).collect::<Vec<_>>(), device)
            }),
            faces: faces.to_vec(),
        }
    }

    /// The mesh's triangles (host copy).
    pub fn faces(&self) -> &[[u32; 3]] {
        &self.faces
    }

    /// `[V, 3]` unit normals `Σ_{f∋v} (p2 − p1) × (p3 − p1)` normalised.
    pub fn compute(&self, positions: &Tensor<2>) -> Result<Tensor<2>> {
        let [p1, p2, p3] = self.index.corners(positions)?;
        let cross = (p2 - p1.clone()).cross(p3 - p1, 1); // |cross| = 2 · area
        let mut acc = positions.zeros_like();
        for corner in &self.corner {
            acc = acc.select_assign(0, corner.clone(), cross.clone(), IndexingUpdateOp::Add);
        }
        let len = acc
            .clone()
            .powi_scalar(2)
            .sum_dim(1)
            .add_scalar(1e-20)
            .sqrt();
        Ok(acc / len)
    }
}

/// How [`collision_loss`] pairs each clothing vertex with a point of the posed body.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CollisionPairing {
    /// PICA's equation: the nearest posed body vertex `v_j` and its area-weighted unit vertex
    /// normal `n_j`. Between far-apart vertices (a loose garment over a coarse body) `(v_i − v_j)·n_j`
    /// is only a rough signed distance.
    #[default]
    NearestVertex,
    /// The exact closest point `c` on the posed body's triangles (a BVH query) and its face's unit
    /// normal `n_f`: `(v_i − c)·n_f` is the signed point–surface distance, the one that
    /// `pica eval`'s clothing-inside-body fraction counts.
    ClosestPoint,
}

/// Which layer the collision penalty's gradient moves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CollisionGradient {
    /// Both layers, as PICA's equation reads: the garment is pushed out and the body in.
    #[default]
    Both,
    /// The clothing only: the posed body is a constant of the penalty, so a penetration cannot
    /// deform the body (whose shape the images and the body model already fix).
    Clothing,
}

/// The collision penalty `mean_i max(ε − d_i, 0)^power` of clothing vertices `cloth [Vc, 3]`
/// against the posed body `body [Vb, 3]` (its triangles and vertex normals in `body_normals`),
/// `[1]`. PICA §3.3 uses `power = 3` with [`CollisionPairing::NearestVertex`]; the pairing is
/// found on the host and held fixed, gradients flow to both layers through `d_i`.
pub fn collision_loss(
    cloth: &Tensor<2>,
    body: &Tensor<2>,
    body_normals: &VertexNormals,
    margin: f32,
    pairing: CollisionPairing,
    power: i32,
) -> Result<Tensor<1>> {
    let d = match pairing {
        CollisionPairing::NearestVertex => nearest_vertex_distance(cloth, body, body_normals)?,
        CollisionPairing::ClosestPoint => closest_point_distance(cloth, body, body_normals)?,
    };
    let pen = d.neg().add_scalar(margin).clamp_min(0.0);
    Ok(pen.powi_scalar(power).mean())
}

/// `(v_i − v_j)·n_j` with `v_j` the nearest body vertex, `[Vc, 1]`.
fn nearest_vertex_distance(
    cloth: &Tensor<2>,
    body: &Tensor<2>,
    body_normals: &VertexNormals,
) -> Result<Tensor<2>> {
    let device = cloth.device();
    let body_host = tensor_points(body.clone())?;
    let cloth_host = tensor_points(cloth.clone())?;
    let tree = PointTree::new(&body_host)?;
    let nearest: Vec<u32> = tree
        .nearest_batch(&cloth_host)?
        .into_iter()
        .map(|n| n.index)
        .collect();
    let idx = int_tensor(&nearest, &device);
    let normals = body_normals.compute(body)?.select(0, idx.clone());
    let vj = body.clone().select(0, idx);
    Ok(((cloth.clone() - vj) * normals).sum_dim(1))
}

/// `(v_i − c_i)·n_f` with `c_i = Σ_k w_k p_{f,k}` the closest point on face `f` (barycentrics
/// `w` fixed from the host query) and `n_f` that face's unit normal, `[Vc, 1]`.
fn closest_point_distance(
    cloth: &Tensor<2>,
    body: &Tensor<2>,
    body_normals: &VertexNormals,
) -> Result<Tensor<2>> {
    let device = cloth.device();
    let faces = body_normals.faces();
    let mesh = Mesh::new(tensor_points(body.clone())?, faces.to_vec())?;
    let found = TriangleBvh::new(&mesh)?.closest_points(&tensor_points(cloth.clone())?)?;
    let n = found.len();
    let corner = |k: usize| -> Tensor<2> {
        let idx: Vec<u32> = found.iter().map(|c| faces[c.face as usize][k]).collect();
        body.clone().select(0, int_tensor(&idx, &device))
    };
    let weight = |k: usize| -> Tensor<2> {
        let w: Vec<f32> = found.iter().map(|c| c.bary[k]).collect();
        Tensor::from_data(TensorData::new(w, [n, 1]), &device)
    };
    let [p1, p2, p3] = [corner(0), corner(1), corner(2)];
    let c = p1.clone() * weight(0) + p2.clone() * weight(1) + p3.clone() * weight(2);
    let (normal, _) = normalize_rows((p2 - p1.clone()).cross(p3 - p1, 1));
    Ok(((cloth.clone() - c) * normal).sum_dim(1))
}
