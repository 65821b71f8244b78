//! A mesh layer's Gaussians from its posed vertices (PICA §3.1, GaMeS) as one backend-extension
//! op: [`mesh_gaussians`], the chain of [`crate::avatar::MeshGaussians::gaussians`] — face
//! frames, anchored means, the frames' quaternions, the scales — in one pass over the faces
//! forward and one backward, instead of ~60 Burn tensor ops (each a copy of `[F, ·]` or
//! `[N, ·]` values, most of them `narrow` slices).
//!
//! # Forward
//!
//! Face `f` has corners `p1, p2, p3` (`faces[f][0..3]`, rows of the posed vertices `P [V, 3]`)
//! and Gaussians `i = f k + j`, `j < k`, at the barycentrics `b_j` (the layout `[k, 3]`, shared
//! by every face). With `|v|_ε = √(|v|² + ε²)`, `ε² = 10⁻²⁰` (the floor of
//! [`crate::geometry::face_frames_tensor`], which keeps a degenerate face finite):
//!
//! * `e1 = p2 − p1`, `e2 = p3 − p1`, `c = e1 × e2`, `n = c / |c|_ε` (the normal `r1`);
//! * `m = (p1 + p2 + p3)/3`, `d1 = p1 − m`, `l1 = |d1|_ε`, `r2 = d1 / l1`, `d2 = p2 − m`,
//!   `l2 = |d2|_ε`, `r3 = n × r2`; the rotation `R = [n r2 r3]` (columns, `R[i][j] = r_j[i]`);
//! * mean `x_i = Σ_a b_ja p_a + δ_i n` (PICA eq. 1, `δ` the normal offsets `[N, 1]`);
//! * quaternion `q_i = v / max(|v|, 10⁻¹²)`, Shepperd's candidate `v` of `R` with the largest
//!   pivot (first wins a tie; see [`crate::avatar::quaternion::rotation_to_quaternion`]): the
//!   candidates are `v = const + Σ ±R[a][b]` (the table `SHEPPERD`), the pivots their diagonal
//!   `1 ± R00 ± R11 ± R22`;
//! * scales `s_i = [ε_flat, l1 e^{σ_i0}, l2 e^{σ_i1}]` (`σ` the log-scales `[N, 2]`).
//!
//! A zero-area face keeps the tensor path's semantics: `n ≈ 0`, so `R = [0 r2 0]` and the
//! quaternion is that of the first largest pivot (the rasterizer normalises nothing further).
//!
//! # Backward
//!
//! Given `∂x_i, ∂q_i, ∂s_i` and `∂R` (each output may be absent), per face:
//!
//! * means: `∂δ_i = ∂x_i · n`, `∂p_a += Σ_j b_ja ∂x_j`, `∂n += Σ_j δ_j ∂x_j`;
//! * scales: `∂σ_i0 = ∂s_i1 l1 e^{σ_i0}`, `∂l1 = Σ_j ∂s_j1 e^{σ_j0}` (the same for `l2`, `σ_i1`);
//! * quaternions: `∂q = Σ_j ∂q_j` (every Gaussian of the face has the face's), then
//!   `∂v = (∂q − q (q·∂q)) / |v|` (`∂q / 10⁻¹²` when the floor binds) and
//!   `∂R[a][b] += ±∂v_t` for each term `±R[a][b]` of the chosen candidate's component `t`;
//! * the frame: `∂n += ∂R[·][0] + r2 × ∂r3`, `∂r2 = ∂R[·][1] + ∂r3 × n`, `∂r3 = ∂R[·][2]`
//!   (`r3 = n × r2`); `∂c = (∂n − n (n·∂n)) / |c|_ε`; `∂e1 = e2 × ∂c`, `∂e2 = ∂c × e1`;
//!   `∂d1 = (∂r2 − r2 (r2·∂r2)) / l1 + ∂l1 r2`, `∂d2 = ∂l2 d2 / l2`;
//! * corners: `∂p1 += ∂d1 − ∂e1 − ∂e2`, `∂p2 += ∂d2 + ∂e1`, `∂p3 += ∂e2`, and every corner
//!   `−(∂d1 + ∂d2)/3` (through `m`); the corners' gradients are summed into `∂P` face by face.
//!
//! # Canonical view directions
//!
//! [`canonical_view_dirs`]: `d'_i = R_fᵀ u_i`, `u_i = (x_i − e)/|x_i − e|_ε` (`e` the eye,
//! `f = i / k`), the colour MLP's input direction in the face's frame. Backward, given `∂d'_i`:
//! `∂R_f += Σ_j u_j ∂d'_jᵀ` (`∂R[a][m] += u_a ∂d'_m`), `∂u_i = R_f ∂d'_i`,
//! `∂x_i = (∂u_i − u_i (u_i·∂u_i)) / |x_i − e|_ε`, `∂e = −Σ_i ∂x_i`.
//!
//! The host op runs the faces over rayon (forward and backward); the vertex scatter is serial,
//! in face order. Other backends (and [`super::OpsPath::Burn`]) run the same equations as Burn
//! tensor ops ([`face_frames_tensor`], `matmul`, `rotation_to_quaternion`), whose autodiff is
//! the reference the tests compare this op with.
#![allow(deprecated)] // burn 0.22 marks NdArray deprecated in favour of Flex.

use super::dense::record3;
use super::rows::host_indices;
use super::{host, use_host_ops};
use crate::avatar::quaternion::rotation_to_quaternion;
use crate::backend::{autodiff_inner, autodiff_lift};
use crate::geometry::{FaceIndex, face_frames_tensor};
use crate::{Error, Result};
use burn::backend::autodiff::checkpoint::{base::Checkpointer, strategy::CheckpointStrategy};
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, NodeGuard, Ops, OpsKind};
use burn::backend::{
    Autodiff, Backend, Dispatch, ExtensionType, NdArray, TensorMetadata, backend_extension,
    tensor::{FloatTensor, IntTensor},
};
use burn::tensor::Tensor;
use glam::Vec3;
use ndarray::{ArcArray, IxDyn};
use rayon::prelude::*;

/// The squared-length floor `ε²` of every normalisation (as in the tensor frames).
const EPS_SQ: f32 = 1e-20;
/// The floor of a quaternion candidate's norm (as in `rotation_to_quaternion`).
const QUAT_NORM_MIN: f32 = 1e-12;
/// Faces per rayon task.
const FACES_PER_TASK: usize = 256;

/// One term `sign · R[row][col]` of a Shepperd candidate component.
type Term = (f32, usize, usize);

/// Shepperd's four candidates `4 q_p q` (`p` the pivot `w, x, y, z`), each component
/// `constant + Σ sign · R[row][col]`, in the order of `rotation_to_quaternion`'s sums (so the
/// host values round the same way); `SHEPPERD[p][p]` is pivot `p`'s value `4 q_p²`.
const SHEPPERD: [[(f32, &[Term]); 4]; 4] = [
    [
        (1.0, &[(1.0, 0, 0), (1.0, 1, 1), (1.0, 2, 2)]),
        (0.0, &[(1.0, 2, 1), (-1.0, 1, 2)]),
        (0.0, &[(1.0, 0, 2), (-1.0, 2, 0)]),
        (0.0, &[(1.0, 1, 0), (-1.0, 0, 1)]),
    ],
    [
        (0.0, &[(1.0, 2, 1), (-1.0, 1, 2)]),
        (1.0, &[(1.0, 0, 0), (-1.0, 1, 1), (-1.0, 2, 2)]),
        (0.0, &[(1.0, 0, 1), (1.0, 1, 0)]),
        (0.0, &[(1.0, 0, 2), (1.0, 2, 0)]),
    ],
    [
        (0.0, &[(1.0, 0, 2), (-1.0, 2, 0)]),
        (0.0, &[(1.0, 0, 1), (1.0, 1, 0)]),
        (1.0, &[(-1.0, 0, 0), (1.0, 1, 1), (-1.0, 2, 2)]),
        (0.0, &[(1.0, 1, 2), (1.0, 2, 1)]),
    ],
    [
        (0.0, &[(1.0, 1, 0), (-1.0, 0, 1)]),
        (0.0, &[(1.0, 0, 2), (1.0, 2, 0)]),
        (0.0, &[(1.0, 1, 2), (1.0, 2, 1)]),
        (1.0, &[(-1.0, 0, 0), (-1.0, 1, 1), (1.0, 2, 2)]),
    ],
];

/// The op's outputs (see the module doc).
#[derive(ExtensionType, Clone, Debug)]
pub struct MeshGaussiansPrimitive<B: Backend> {
    /// `[N, 3]`.
    pub means: FloatTensor<B>,
    /// `[N, 4]` unit `(w, x, y, z)`.
    pub quats: FloatTensor<B>,
    /// `[N, 3]`.
    pub scales: FloatTensor<B>,
    /// `[F, 3, 3]`, columns `n, r2, r3`.
    pub rotation: FloatTensor<B>,
}

/// One output of [`mesh_gaussians`] (whose gradient a backward call is given).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GaussianOutput {
    Means,
    Quats,
    Scales,
    Rotation,
}

/// Gradients of [`mesh_gaussians`] with respect to its differentiable inputs.
#[derive(ExtensionType, Clone, Debug)]
pub struct MeshGaussiansGradsPrimitive<B: Backend> {
    /// `[V, 3]`.
    pub posed: FloatTensor<B>,
    /// `[N, 1]`.
    pub offsets: FloatTensor<B>,
    /// `[N, 2]`.
    pub log_scales: FloatTensor<B>,
}

/// Gradients of [`canonical_view_dirs`] with respect to its three inputs.
#[derive(ExtensionType, Clone, Debug)]
pub struct ViewDirsGradsPrimitive<B: Backend> {
    /// `[N, 3]`.
    pub means: FloatTensor<B>,
    /// `[F, 3, 3]`.
    pub rotation: FloatTensor<B>,
    /// `[1, 3]`.
    pub eye: FloatTensor<B>,
}

/// A mesh layer's Gaussians from its posed vertices (see the module doc for the equations).
#[backend_extension(Autodiff, NdArray)]
pub trait MeshGaussiansBackend: Backend {
    /// `posed [V, 3]`, `faces [3F]` (face-major corner indices, each `< V`), `layout [k, 3]`,
    /// `offsets [Fk, 1]`, `log_scales [Fk, 2]`.
    fn mesh_gaussians_forward(
        posed: FloatTensor<Self>,
        faces: IntTensor<Self>,
        layout: FloatTensor<Self>,
        offsets: FloatTensor<Self>,
        log_scales: FloatTensor<Self>,
        flat_scale: f32,
    ) -> MeshGaussiansPrimitive<Self>;

    /// The gradients given `grad`, that of `output` (the other outputs' count as zero).
    fn mesh_gaussians_backward(
        posed: FloatTensor<Self>,
        faces: IntTensor<Self>,
        layout: FloatTensor<Self>,
        offsets: FloatTensor<Self>,
        log_scales: FloatTensor<Self>,
        output: GaussianOutput,
        grad: FloatTensor<Self>,
    ) -> MeshGaussiansGradsPrimitive<Self>;

    /// `means [N, 3]`, `rotation [F, 3, 3]` (`N` a multiple of `F`), `eye [1, 3]` → `[N, 3]`.
    fn view_dirs_forward(
        means: FloatTensor<Self>,
        rotation: FloatTensor<Self>,
        eye: FloatTensor<Self>,
    ) -> FloatTensor<Self>;

    /// The gradients given `grad`, that of the directions.
    fn view_dirs_backward(
        means: FloatTensor<Self>,
        rotation: FloatTensor<Self>,
        eye: FloatTensor<Self>,
        grad: FloatTensor<Self>,
    ) -> ViewDirsGradsPrimitive<Self>;
}

/// The Gaussians of one mesh layer, before opacity and features.
#[derive(Debug, Clone)]
pub struct MeshGaussianTensors {
    /// `[N, 3]`.
    pub means: Tensor<2>,
    /// `[N, 4]` unit `(w, x, y, z)`.
    pub quats: Tensor<2>,
    /// `[N, 3]`, `[ε_flat, l1 e^{σ0}, l2 e^{σ1}]`.
    pub scales: Tensor<2>,
    /// `[F, 3, 3]` the face frames, columns `r1 = n, r2, r3`.
    pub rotation: Tensor<3>,
}

/// The Gaussians of a mesh layer (see the module doc): `posed [V, 3]` on the faces of `index`,
/// `layout [k, 3]` the barycentrics every face shares, `offsets [Fk, 1]` the normal offsets δ,
/// `log_scales [Fk, 2]`, `flat_scale` ε_flat. Errors on mismatched shapes.
pub fn mesh_gaussians(
    posed: &Tensor<2>,
    index: &FaceIndex,
    layout: &Tensor<2>,
    offsets: Tensor<2>,
    log_scales: Tensor<2>,
    flat_scale: f32,
) -> Result<MeshGaussianTensors> {
    index.check_positions(posed)?;
    let f = index.face_count();
    let [k, three] = layout.dims();
    let n = f * k;
    let bad = |what: &str, want: [usize; 2], got: [usize; 2]| {
        Error::invalid(
            "mesh Gaussians",
            format!("{what} must be {want:?}, got {got:?}"),
        )
    };
    if three != 3 || k == 0 {
        return Err(bad("the layout", [k.max(1), 3], [k, three]));
    }
    if offsets.dims() != [n, 1] {
        return Err(bad("the offsets", [n, 1], offsets.dims()));
    }
    if log_scales.dims() != [n, 2] {
        return Err(bad("the log-scales", [n, 2], log_scales.dims()));
    }
    if !use_host_ops(&posed.device(), posed.dtype()) {
        return Ok(burn_path(
            posed, index, layout, offsets, log_scales, flat_scale,
        ));
    }
    let out = <Dispatch as MeshGaussiansBackend>::mesh_gaussians_forward(
        posed.clone().into_dispatch(),
        index.flat().clone().into_dispatch(),
        layout.clone().into_dispatch(),
        offsets.into_dispatch(),
        log_scales.into_dispatch(),
        flat_scale,
    );
    Ok(MeshGaussianTensors {
        means: Tensor::from_dispatch(out.means),
        quats: Tensor::from_dispatch(out.quats),
        scales: Tensor::from_dispatch(out.scales),
        rotation: Tensor::from_dispatch(out.rotation),
    })
}

/// The canonicalised unit view directions `d'_i = R_fᵀ (x_i − e)/|x_i − e|_ε` `[N, 3]` of the
/// Gaussians `means [N, 3]` on faces with frames `rotation [F, 3, 3]` (Gaussian `i` on face
/// `i / k`, `N = F k`), seen from `eye [1, 3]` (see the module doc). Errors on mismatched shapes.
pub fn canonical_view_dirs(
    means: Tensor<2>,
    rotation: Tensor<3>,
    eye: Tensor<2>,
) -> Result<Tensor<2>> {
    let [n, c] = means.dims();
    let [f, r1, r2] = rotation.dims();
    if c != 3 || r1 != 3 || r2 != 3 || eye.dims() != [1, 3] || f == 0 || n % f != 0 {
        return Err(Error::invalid(
            "canonical view directions",
            format!(
                "means [F k, 3], rotation [F, 3, 3] and eye [1, 3], got {:?}, {:?} and {:?}",
                means.dims(),
                rotation.dims(),
                eye.dims()
            ),
        ));
    }
    if !use_host_ops(&means.device(), means.dtype()) {
        let d = means - eye;
        let d = d.clone() / d.powi_scalar(2).sum_dim(1).add_scalar(EPS_SQ).sqrt();
        // d'_m = Σ_i d_i R[i, m]: row vectors times the face's R, batched over faces.
        return Ok(d.reshape([f, n / f, 3]).matmul(rotation).reshape([n, 3]));
    }
    Ok(Tensor::from_dispatch(
        <Dispatch as MeshGaussiansBackend>::view_dirs_forward(
            means.into_dispatch(),
            rotation.into_dispatch(),
            eye.into_dispatch(),
        ),
    ))
}

/// The same Gaussians as Burn tensor ops (the reference, and every non-host backend).
fn burn_path(
    posed: &Tensor<2>,
    index: &FaceIndex,
    layout: &Tensor<2>,
    offsets: Tensor<2>,
    log_scales: Tensor<2>,
    flat_scale: f32,
) -> MeshGaussianTensors {
    let f = index.face_count();
    let k = layout.dims()[0];
    let n = f * k;
    // Everything per face, then broadcast over the face's k Gaussians: the layout is the same
    // on every face and the Gaussians are face-major, so no per-Gaussian gathers. The shapes
    // were checked by the caller, so the frames cannot fail.
    let frames = face_frames_tensor(posed, index).expect("positions checked");
    let corners = Tensor::stack::<3>(index.corners(posed).expect("positions checked").to_vec(), 1); // [F, 3, 3]
    let on_face = layout.clone().unsqueeze_dim::<3>(0).matmul(corners); // [F, k, 3]
    let means = (on_face + frames.normal.unsqueeze_dim::<3>(1) * offsets.reshape([f, k, 1]))
        .reshape([n, 3]);
    let quats = rotation_to_quaternion(frames.rotation.clone())
        .unsqueeze_dim::<3>(1)
        .repeat_dim(1, k)
        .reshape([n, 4]);
    let in_plane = (frames.lengths.unsqueeze_dim::<3>(1) * log_scales.exp().reshape([f, k, 2]))
        .reshape([n, 2]);
    let scales = Tensor::cat(
        vec![Tensor::full([n, 1], flat_scale, &posed.device()), in_plane],
        1,
    );
    MeshGaussianTensors {
        means,
        quats,
        scales,
        rotation: frames.rotation,
    }
}

/// `|v|_ε = √(|v|² + ε²)`, in the tensor path's order (`x² + y² + z²`, then `+ ε²`).
fn len_eps(v: Vec3) -> f32 {
    (v.x * v.x + v.y * v.y + v.z * v.z + EPS_SQ).sqrt()
}

/// One face's frame and the intermediates its backward needs.
struct Frame {
    e1: Vec3,
    e2: Vec3,
    /// `|c|_ε`.
    cross_len: f32,
    n: Vec3,
    l1: f32,
    r2: Vec3,
    d2: Vec3,
    l2: f32,
    r3: Vec3,
}

impl Frame {
    fn new([p1, p2, p3]: [Vec3; 3]) -> Self {
        let centre = (p1 + p2 + p3) / 3.0;
        let (e1, e2) = (p2 - p1, p3 - p1);
        let c = e1.cross(e2);
        let cross_len = len_eps(c);
        let n = c / cross_len;
        let d1 = p1 - centre;
        let l1 = len_eps(d1);
        let r2 = d1 / l1;
        let d2 = p2 - centre;
        let l2 = len_eps(d2);
        Self {
            e1,
            e2,
            cross_len,
            n,
            l1,
            r2,
            d2,
            l2,
            r3: n.cross(r2),
        }
    }

    /// `R[row][col]`.
    fn rotation(&self) -> [[f32; 3]; 3] {
        let (n, r2, r3) = (self.n, self.r2, self.r3);
        [[n.x, r2.x, r3.x], [n.y, r2.y, r3.y], [n.z, r2.z, r3.z]]
    }
}

/// Shepperd's pick for `r`: the pivot and its candidate `v` (unnormalised).
fn shepperd(r: &[[f32; 3]; 3]) -> (usize, [f32; 4]) {
    let eval = |(constant, terms): (f32, &[Term])| {
        terms.iter().fold(constant, |acc, &(sign, a, b)| {
            if sign > 0.0 {
                acc + r[a][b]
            } else {
                acc - r[a][b]
            }
        })
    };
    let mut pivot = 0;
    let mut best = eval(SHEPPERD[0][0]);
    for (p, row) in SHEPPERD.iter().enumerate().skip(1) {
        let value = eval(row[p]);
        if value > best {
            (pivot, best) = (p, value);
        }
    }
    (pivot, SHEPPERD[pivot].map(eval))
}

/// `|v|` floored at [`QUAT_NORM_MIN`], and whether the floor binds.
fn quat_norm(v: &[f32; 4]) -> (f32, bool) {
    let norm = v.iter().map(|x| x * x).sum::<f32>().sqrt();
    if norm < QUAT_NORM_MIN {
        (QUAT_NORM_MIN, true)
    } else {
        (norm, false)
    }
}

fn vec3(s: &[f32]) -> Vec3 {
    Vec3::new(s[0], s[1], s[2])
}

/// The host op's inputs as f32 slices.
struct HostMesh<'a> {
    posed: &'a [f32],
    faces: &'a [usize],
    layout: &'a [f32],
    offsets: &'a [f32],
    log_scales: &'a [f32],
    k: usize,
}

impl HostMesh<'_> {
    fn face_count(&self) -> usize {
        self.faces.len() / 3
    }

    fn corners(&self, f: usize) -> [Vec3; 3] {
        std::array::from_fn(|a| {
            let v = self.faces[3 * f + a];
            vec3(&self.posed[3 * v..3 * v + 3])
        })
    }

    /// Barycentric `b_ja`.
    fn bary(&self, j: usize, a: usize) -> f32 {
        self.layout[3 * j + a]
    }
}

/// Reads the host inputs and runs `body` on them (shape checks: see [`mesh_gaussians`]).
fn with_host<R>(
    posed: &FloatTensor<NdArray>,
    faces: &IntTensor<NdArray>,
    layout: &FloatTensor<NdArray>,
    offsets: &FloatTensor<NdArray>,
    log_scales: &FloatTensor<NdArray>,
    body: impl FnOnce(&HostMesh) -> R,
) -> R {
    let (ps, pv) = host(posed, "mesh Gaussians posed vertices");
    let (ls, lv) = host(layout, "mesh Gaussians layout");
    let (_, ov) = host(offsets, "mesh Gaussians offsets");
    let (_, sv) = host(log_scales, "mesh Gaussians log-scales");
    let faces = host_indices(faces, ps[0], "mesh Gaussians");
    let k = ls[0];
    let f = faces.len() / 3;
    assert!(
        ps.len() == 2 && ps[1] == 3 && faces.len() == 3 * f && ls == [k, 3],
        "mesh Gaussians: posed {ps:?}, layout {ls:?}, {} face indices",
        faces.len()
    );
    assert!(
        ov.len() == f * k && sv.len() == 2 * f * k,
        "mesh Gaussians: {} offsets and {} log-scales for {f} faces × {k}",
        ov.len(),
        sv.len()
    );
    body(&HostMesh {
        posed: &pv,
        faces: &faces,
        layout: &lv,
        offsets: &ov,
        log_scales: &sv,
        k,
    })
}

fn tensor(values: Vec<f32>, shape: &[usize]) -> FloatTensor<NdArray> {
    ArcArray::from_shape_vec(IxDyn(shape), values)
        .expect("the shape matches the values")
        .into()
}

fn host_forward(mesh: &HostMesh, flat_scale: f32) -> [Vec<f32>; 4] {
    let (f, k) = (mesh.face_count(), mesh.k);
    let n = f * k;
    let (mut means, mut quats) = (vec![0.0f32; 3 * n], vec![0.0f32; 4 * n]);
    let (mut scales, mut rotation) = (vec![0.0f32; 3 * n], vec![0.0f32; 9 * f]);
    means
        .par_chunks_mut(3 * k)
        .zip(quats.par_chunks_mut(4 * k))
        .zip(scales.par_chunks_mut(3 * k))
        .zip(rotation.par_chunks_mut(9))
        .enumerate()
        .with_min_len(FACES_PER_TASK)
        .for_each(|(face, (((x, q), s), rot))| {
            let p = mesh.corners(face);
            let frame = Frame::new(p);
            let r = frame.rotation();
            rot.copy_from_slice(r.as_flattened());
            let (_, v) = shepperd(&r);
            let (norm, _) = quat_norm(&v);
            let quat = v.map(|c| c / norm);
            for j in 0..k {
                let i = face * k + j;
                // Σ_a b_ja p_a in the matmul's order, then + δ n.
                let on_face = p[0] * mesh.bary(j, 0) + p[1] * mesh.bary(j, 1);
                let on_face = on_face + p[2] * mesh.bary(j, 2);
                x[3 * j..3 * j + 3]
                    .copy_from_slice(&(on_face + frame.n * mesh.offsets[i]).to_array());
                q[4 * j..4 * j + 4].copy_from_slice(&quat);
                s[3 * j] = flat_scale;
                s[3 * j + 1] = frame.l1 * mesh.log_scales[2 * i].exp();
                s[3 * j + 2] = frame.l2 * mesh.log_scales[2 * i + 1].exp();
            }
        });
    [means, quats, scales, rotation]
}

/// The output gradients as host slices (zero: `None`).
struct OutputGrads<'a> {
    means: Option<&'a [f32]>,
    quats: Option<&'a [f32]>,
    scales: Option<&'a [f32]>,
    rotation: Option<&'a [f32]>,
}

/// `[∂P, ∂δ, ∂σ]` (see the module doc).
fn host_backward(mesh: &HostMesh, grads: &OutputGrads, vertices: usize) -> [Vec<f32>; 3] {
    let (f, k) = (mesh.face_count(), mesh.k);
    let n = f * k;
    let (mut d_offsets, mut d_log_scales) = (vec![0.0f32; n], vec![0.0f32; 2 * n]);
    let mut d_corners = vec![0.0f32; 9 * f];
    d_corners
        .par_chunks_mut(9)
        .zip(d_offsets.par_chunks_mut(k))
        .zip(d_log_scales.par_chunks_mut(2 * k))
        .enumerate()
        .with_min_len(FACES_PER_TASK)
        .for_each(|(face, ((dp_out, d_delta), d_sigma))| {
            let p = mesh.corners(face);
            let fr = Frame::new(p);
            let mut dp = [Vec3::ZERO; 3];
            let mut dn = Vec3::ZERO;
            let mut dr = [[0.0f32; 3]; 3];
            let (mut dl1, mut dl2) = (0.0f32, 0.0f32);
            if let Some(gx) = grads.means {
                for (j, dd) in d_delta.iter_mut().enumerate() {
                    let i = face * k + j;
                    let g = vec3(&gx[3 * i..3 * i + 3]);
                    *dd = g.dot(fr.n);
                    dn += mesh.offsets[i] * g;
                    for (a, dpa) in dp.iter_mut().enumerate() {
                        *dpa += mesh.bary(j, a) * g;
                    }
                }
            }
            if let Some(gs) = grads.scales {
                for j in 0..k {
                    let i = face * k + j;
                    let (e0, e1) = (
                        mesh.log_scales[2 * i].exp(),
                        mesh.log_scales[2 * i + 1].exp(),
                    );
                    let (g1, g2) = (gs[3 * i + 1], gs[3 * i + 2]);
                    d_sigma[2 * j] = g1 * fr.l1 * e0;
                    d_sigma[2 * j + 1] = g2 * fr.l2 * e1;
                    dl1 += g1 * e0;
                    dl2 += g2 * e1;
                }
            }
            if let Some(gq) = grads.quats {
                let mut g = [0.0f32; 4];
                for j in 0..k {
                    let i = face * k + j;
                    for (t, gt) in g.iter_mut().enumerate() {
                        *gt += gq[4 * i + t];
                    }
                }
                let (pivot, v) = shepperd(&fr.rotation());
                let (norm, floored) = quat_norm(&v);
                let dv: [f32; 4] = if floored {
                    g.map(|gt| gt / norm)
                } else {
                    let q = v.map(|c| c / norm);
                    let qg: f32 = q.iter().zip(&g).map(|(a, b)| a * b).sum();
                    std::array::from_fn(|t| (g[t] - q[t] * qg) / norm)
                };
                for (t, &(_, terms)) in SHEPPERD[pivot].iter().enumerate() {
                    for &(sign, a, b) in terms {
                        dr[a][b] += sign * dv[t];
                    }
                }
            }
            if let Some(gr) = grads.rotation {
                for (a, row) in dr.iter_mut().enumerate() {
                    for (b, d) in row.iter_mut().enumerate() {
                        *d += gr[9 * face + 3 * a + b];
                    }
                }
            }
            let column = |b: usize| Vec3::new(dr[0][b], dr[1][b], dr[2][b]);
            let dr3 = column(2);
            dn += column(0) + fr.r2.cross(dr3);
            let dr2 = column(1) + dr3.cross(fr.n);
            let dc = (dn - fr.n * fr.n.dot(dn)) / fr.cross_len;
            let de1 = fr.e2.cross(dc);
            let de2 = dc.cross(fr.e1);
            let dd1 = (dr2 - fr.r2 * fr.r2.dot(dr2)) / fr.l1 + dl1 * fr.r2;
            let dd2 = dl2 * fr.d2 / fr.l2;
            let via_centre = (dd1 + dd2) / 3.0;
            dp[0] += dd1 - de1 - de2 - via_centre;
            dp[1] += dd2 + de1 - via_centre;
            dp[2] += de2 - via_centre;
            for (a, d) in dp.iter().enumerate() {
                dp_out[3 * a..3 * a + 3].copy_from_slice(&d.to_array());
            }
        });
    let mut d_posed = vec![0.0f32; 3 * vertices];
    for (corner, d) in mesh.faces.iter().zip(d_corners.chunks_exact(3)) {
        for (o, &g) in d_posed[3 * corner..3 * corner + 3].iter_mut().zip(d) {
            *o += g;
        }
    }
    [d_posed, d_offsets, d_log_scales]
}

/// The view-direction op's host inputs: `[N, 3]`, `[F, 9]`, the eye, `k`.
fn view_dirs_host<R>(
    means: &FloatTensor<NdArray>,
    rotation: &FloatTensor<NdArray>,
    eye: &FloatTensor<NdArray>,
    body: impl FnOnce(&[f32], &[f32], Vec3, usize) -> R,
) -> R {
    let (ms, mv) = host(means, "view directions means");
    let (rs, rv) = host(rotation, "view directions rotation");
    let (_, ev) = host(eye, "view directions eye");
    assert!(
        ms.len() == 2 && ms[1] == 3 && rs.len() == 3 && rs[0] > 0 && rs[1..] == [3, 3],
        "view directions: means {ms:?}, rotation {rs:?}"
    );
    assert!(
        ms[0] % rs[0] == 0 && ev.len() == 3,
        "view directions: {} Gaussians on {} faces, an eye of {}",
        ms[0],
        rs[0],
        ev.len()
    );
    body(&mv, &rv, vec3(&ev), ms[0] / rs[0])
}

/// `u = (x − e)/|x − e|_ε` and `|x − e|_ε`.
fn unit_dir(x: &[f32], eye: Vec3) -> (Vec3, f32) {
    let d = vec3(x) - eye;
    let len = len_eps(d);
    (d / len, len)
}

impl MeshGaussiansBackend for NdArray {
    fn view_dirs_forward(
        means: FloatTensor<Self>,
        rotation: FloatTensor<Self>,
        eye: FloatTensor<Self>,
    ) -> FloatTensor<Self> {
        view_dirs_host(&means, &rotation, &eye, |x, r, eye, k| {
            let n = x.len() / 3;
            let mut out = vec![0.0f32; 3 * n];
            out.par_chunks_mut(3 * k)
                .zip(x.par_chunks(3 * k).zip(r.par_chunks(9)))
                .with_min_len(FACES_PER_TASK)
                .for_each(|(o, (x, r))| {
                    for (o, x) in o.chunks_exact_mut(3).zip(x.chunks_exact(3)) {
                        let (u, _) = unit_dir(x, eye);
                        for (m, om) in o.iter_mut().enumerate() {
                            *om = u.x * r[m] + u.y * r[3 + m] + u.z * r[6 + m];
                        }
                    }
                });
            tensor(out, &[n, 3])
        })
    }

    fn view_dirs_backward(
        means: FloatTensor<Self>,
        rotation: FloatTensor<Self>,
        eye: FloatTensor<Self>,
        grad: FloatTensor<Self>,
    ) -> ViewDirsGradsPrimitive<Self> {
        let (_, g) = host(&grad, "view directions gradient");
        view_dirs_host(&means, &rotation, &eye, |x, r, eye, k| {
            let (n, f) = (x.len() / 3, r.len() / 9);
            assert_eq!(g.len(), 3 * n, "view directions: gradient size");
            let (mut dx, mut dr) = (vec![0.0f32; 3 * n], vec![0.0f32; 9 * f]);
            dx.par_chunks_mut(3 * k)
                .zip(dr.par_chunks_mut(9))
                .zip(x.par_chunks(3 * k).zip(r.par_chunks(9)))
                .zip(g.par_chunks(3 * k))
                .with_min_len(FACES_PER_TASK)
                .for_each(|(((dx, dr), (x, r)), g)| {
                    for ((dx, x), g) in dx
                        .chunks_exact_mut(3)
                        .zip(x.chunks_exact(3))
                        .zip(g.chunks_exact(3))
                    {
                        let (u, len) = unit_dir(x, eye);
                        let u = u.to_array();
                        let mut du = [0.0f32; 3];
                        for a in 0..3 {
                            for m in 0..3 {
                                dr[3 * a + m] += u[a] * g[m];
                                du[a] += r[3 * a + m] * g[m];
                            }
                        }
                        let (u, du) = (Vec3::from_array(u), Vec3::from_array(du));
                        dx.copy_from_slice(&((du - u * u.dot(du)) / len).to_array());
                    }
                });
            let mut d_eye = [0.0f32; 3];
            for row in dx.chunks_exact(3) {
                for (e, &v) in d_eye.iter_mut().zip(row) {
                    *e -= v;
                }
            }
            ViewDirsGradsPrimitive {
                means: tensor(dx, &[n, 3]),
                rotation: tensor(dr, &[f, 3, 3]),
                eye: tensor(d_eye.to_vec(), &[1, 3]),
            }
        })
    }

    fn mesh_gaussians_forward(
        posed: FloatTensor<Self>,
        faces: IntTensor<Self>,
        layout: FloatTensor<Self>,
        offsets: FloatTensor<Self>,
        log_scales: FloatTensor<Self>,
        flat_scale: f32,
    ) -> MeshGaussiansPrimitive<Self> {
        with_host(&posed, &faces, &layout, &offsets, &log_scales, |mesh| {
            let (f, n) = (mesh.face_count(), mesh.face_count() * mesh.k);
            let [means, quats, scales, rotation] = host_forward(mesh, flat_scale);
            MeshGaussiansPrimitive {
                means: tensor(means, &[n, 3]),
                quats: tensor(quats, &[n, 4]),
                scales: tensor(scales, &[n, 3]),
                rotation: tensor(rotation, &[f, 3, 3]),
            }
        })
    }

    fn mesh_gaussians_backward(
        posed: FloatTensor<Self>,
        faces: IntTensor<Self>,
        layout: FloatTensor<Self>,
        offsets: FloatTensor<Self>,
        log_scales: FloatTensor<Self>,
        output: GaussianOutput,
        grad: FloatTensor<Self>,
    ) -> MeshGaussiansGradsPrimitive<Self> {
        let (_, g) = host(&grad, "mesh Gaussians output gradient");
        let vertices = posed.shape()[0];
        with_host(&posed, &faces, &layout, &offsets, &log_scales, |mesh| {
            let (f, n) = (mesh.face_count(), mesh.face_count() * mesh.k);
            let want = match output {
                GaussianOutput::Means | GaussianOutput::Scales => 3 * n,
                GaussianOutput::Quats => 4 * n,
                GaussianOutput::Rotation => 9 * f,
            };
            assert_eq!(g.len(), want, "mesh Gaussians: {output:?} gradient size");
            let only = |o: GaussianOutput| (o == output).then_some(&g[..]);
            let grads = OutputGrads {
                means: only(GaussianOutput::Means),
                quats: only(GaussianOutput::Quats),
                scales: only(GaussianOutput::Scales),
                rotation: only(GaussianOutput::Rotation),
            };
            let [dp, d_off, d_ls] = host_backward(mesh, &grads, vertices);
            MeshGaussiansGradsPrimitive {
                posed: tensor(dp, &[vertices, 3]),
                offsets: tensor(d_off, &[n, 1]),
                log_scales: tensor(d_ls, &[n, 2]),
            }
        })
    }
}

/// What every output's backward node keeps: the op's inputs on the inner backend.
#[derive(Clone, Debug)]
struct GaussiansState<B: Backend> {
    posed: FloatTensor<B>,
    faces: IntTensor<B>,
    layout: FloatTensor<B>,
    offsets: FloatTensor<B>,
    log_scales: FloatTensor<B>,
}

impl<B: MeshGaussiansBackend> GaussiansState<B> {
    fn backward(
        self,
        output: GaussianOutput,
        grad: FloatTensor<B>,
    ) -> MeshGaussiansGradsPrimitive<B> {
        B::mesh_gaussians_backward(
            self.posed,
            self.faces,
            self.layout,
            self.offsets,
            self.log_scales,
            output,
            grad,
        )
    }
}

/// The node of the means: parents posed vertices and offsets.
#[derive(Debug)]
struct MeansBackward;
/// The node of the quaternions or the rotation: parent the posed vertices.
#[derive(Debug)]
struct FrameBackward(GaussianOutput);
/// The node of the scales: parents posed vertices and log-scales.
#[derive(Debug)]
struct ScalesBackward;

/// Adds each value to its parent's gradient (parents that need none are `None`).
macro_rules! register {
    ($grads:expr, $parents:expr, $values:expr) => {
        for (parent, value) in $parents.into_iter().zip($values) {
            if let Some(node) = parent {
                $grads.register::<B>(node.id, value);
            }
        }
    };
}

impl<B: MeshGaussiansBackend> Backward<B, 2> for MeansBackward {
    type State = GaussiansState<B>;

    fn backward(self, ops: Ops<Self::State, 2>, grads: &mut Gradients, _: &mut Checkpointer) {
        let grad = grads.consume::<B>(&ops.node);
        let g = ops.state.backward(GaussianOutput::Means, grad);
        register!(grads, ops.parents, [g.posed, g.offsets]);
    }
}

impl<B: MeshGaussiansBackend> Backward<B, 1> for FrameBackward {
    type State = GaussiansState<B>;

    fn backward(self, ops: Ops<Self::State, 1>, grads: &mut Gradients, _: &mut Checkpointer) {
        let grad = grads.consume::<B>(&ops.node);
        let g = ops.state.backward(self.0, grad);
        register!(grads, ops.parents, [g.posed]);
    }
}

impl<B: MeshGaussiansBackend> Backward<B, 2> for ScalesBackward {
    type State = GaussiansState<B>;

    fn backward(self, ops: Ops<Self::State, 2>, grads: &mut Gradients, _: &mut Checkpointer) {
        let grad = grads.consume::<B>(&ops.node);
        let g = ops.state.backward(GaussianOutput::Scales, grad);
        register!(grads, ops.parents, [g.posed, g.log_scales]);
    }
}

/// The node of the view directions: parents means, rotation, eye.
#[derive(Debug)]
struct ViewDirsBackward;

impl<B: MeshGaussiansBackend> Backward<B, 3> for ViewDirsBackward {
    /// Means, rotation, eye.
    type State = [FloatTensor<B>; 3];

    fn backward(self, ops: Ops<Self::State, 3>, grads: &mut Gradients, _: &mut Checkpointer) {
        let grad = grads.consume::<B>(&ops.node);
        let [x, r, e] = ops.state;
        let g = B::view_dirs_backward(x, r, e, grad);
        register!(grads, ops.parents, [g.means, g.rotation, g.eye]);
    }
}

/// One output as a node of the graph with `parents` (their gradients: [`GaussiansState`]).
fn track<B, C, BO, const N: usize>(
    backward: BO,
    parents: [NodeGuard; N],
    state: &GaussiansState<B>,
    out: FloatTensor<B>,
) -> FloatTensor<Autodiff<B, C>>
where
    B: MeshGaussiansBackend,
    C: CheckpointStrategy,
    BO: Backward<B, N, State = GaussiansState<B>>,
{
    match backward.prepare::<C>(parents).compute_bound().stateful() {
        OpsKind::Tracked(prep) => prep.finish(state.clone(), out),
        OpsKind::UnTracked(prep) => prep.finish(out),
    }
}

impl<B: MeshGaussiansBackend, C: CheckpointStrategy> MeshGaussiansBackend for Autodiff<B, C> {
    fn view_dirs_forward(
        means: FloatTensor<Self>,
        rotation: FloatTensor<Self>,
        eye: FloatTensor<Self>,
    ) -> FloatTensor<Self> {
        record3::<B, C, _>(
            ViewDirsBackward,
            [means, rotation, eye],
            |[x, r, e]| B::view_dirs_forward(x.clone(), r.clone(), e.clone()),
            |inputs| inputs,
        )
    }

    /// Not differentiated again (no second-order gradients): runs on the inner backend.
    fn view_dirs_backward(
        means: FloatTensor<Self>,
        rotation: FloatTensor<Self>,
        eye: FloatTensor<Self>,
        grad: FloatTensor<Self>,
    ) -> ViewDirsGradsPrimitive<Self> {
        let g = B::view_dirs_backward(
            autodiff_inner::<B, C>(means),
            autodiff_inner::<B, C>(rotation),
            autodiff_inner::<B, C>(eye),
            autodiff_inner::<B, C>(grad),
        );
        ViewDirsGradsPrimitive {
            means: autodiff_lift::<B, C>(g.means),
            rotation: autodiff_lift::<B, C>(g.rotation),
            eye: autodiff_lift::<B, C>(g.eye),
        }
    }

    /// One forward on the inner backend; each output is its own node (parents: the inputs it
    /// depends on), whose backward is the op's backward with that output's gradient alone.
    fn mesh_gaussians_forward(
        posed: FloatTensor<Self>,
        faces: IntTensor<Self>,
        layout: FloatTensor<Self>,
        offsets: FloatTensor<Self>,
        log_scales: FloatTensor<Self>,
        flat_scale: f32,
    ) -> MeshGaussiansPrimitive<Self> {
        let guard = |t: &FloatTensor<Self>| t.clone().into_parts().1;
        let posed_guards: [NodeGuard; 4] = std::array::from_fn(|_| guard(&posed));
        let (offsets_guard, ls_guard) = (guard(&offsets), guard(&log_scales));
        let state: GaussiansState<B> = GaussiansState {
            posed: posed.into_parts().0,
            faces,
            layout: autodiff_inner::<B, C>(layout),
            offsets: offsets.into_parts().0,
            log_scales: log_scales.into_parts().0,
        };
        let out = B::mesh_gaussians_forward(
            state.posed.clone(),
            state.faces.clone(),
            state.layout.clone(),
            state.offsets.clone(),
            state.log_scales.clone(),
            flat_scale,
        );
        let [g_means, g_quats, g_scales, g_rotation] = posed_guards;
        MeshGaussiansPrimitive {
            means: track::<B, C, _, 2>(MeansBackward, [g_means, offsets_guard], &state, out.means),
            quats: track::<B, C, _, 1>(
                FrameBackward(GaussianOutput::Quats),
                [g_quats],
                &state,
                out.quats,
            ),
            scales: track::<B, C, _, 2>(ScalesBackward, [g_scales, ls_guard], &state, out.scales),
            rotation: track::<B, C, _, 1>(
                FrameBackward(GaussianOutput::Rotation),
                [g_rotation],
                &state,
                out.rotation,
            ),
        }
    }

    /// Not differentiated again (no second-order gradients): runs on the inner backend.
    fn mesh_gaussians_backward(
        posed: FloatTensor<Self>,
        faces: IntTensor<Self>,
        layout: FloatTensor<Self>,
        offsets: FloatTensor<Self>,
        log_scales: FloatTensor<Self>,
        output: GaussianOutput,
        grad: FloatTensor<Self>,
    ) -> MeshGaussiansGradsPrimitive<Self> {
        let g = B::mesh_gaussians_backward(
            autodiff_inner::<B, C>(posed),
            faces,
            autodiff_inner::<B, C>(layout),
            autodiff_inner::<B, C>(offsets),
            autodiff_inner::<B, C>(log_scales),
            output,
            autodiff_inner::<B, C>(grad),
        );
        MeshGaussiansGradsPrimitive {
            posed: autodiff_lift::<B, C>(g.posed),
            offsets: autodiff_lift::<B, C>(g.offsets),
            log_scales: autodiff_lift::<B, C>(g.log_scales),
        }
    }
}
