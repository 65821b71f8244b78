//! Linear blend skinning on Burn tensors, the forward pass of `smplx.lbs.lbs` (research note
//! `anchor-avatars-formats.md` §1b, steps 2–6), batched over frames and differentiable with
//! respect to pose, betas, expression, translation and the skinning weights.

use super::kinematics::{JointTransforms, rigid_transforms};
use super::model::BodyModel;
use super::params::{BodyParams, BodySequence, fit_len};
use super::rotation::rodrigues;
use crate::{Error, Result};
use burn::tensor::{Device, Tensor, TensorData};
use ndarray::{ArrayBase, Data, Dimension};

/// A host array as a tensor of rank `D` on `device`.
pub fn tensor_from_array<const D: usize, S, Dm>(a: &ArrayBase<S, Dm>, device: &Device) -> Tensor<D>
where
    S: Data<Elem = f32>,
    Dm: Dimension,
{
    let shape: Vec<usize> = a.shape().to_vec();
    Tensor::from_data(
        TensorData::new(a.iter().copied().collect::<Vec<f32>>(), shape),
        device,
    )
}

/// A [`BodyModel`] as tensors laid out for [`lbs`].
///
/// Fields are public so a caller can make any of them a learnable leaf, e.g.
/// `body.weights = body.weights.require_grad()` to optimise the skinning weights.
#[derive(Debug, Clone)]
pub struct BodyTensors {
    /// (V, 3) rest template.
    pub v_template: Tensor<2>,
    /// (S, 3V) shape directions, `None` when S = 0 (row s = direction s flattened vertex-major).
    pub shapedirs: Option<Tensor<2>>,
    /// (E, 3V) expression directions, `None` when E = 0.
    pub exprdirs: Option<Tensor<2>>,
    /// (9(J − 1), 3V) pose-corrective directions (smplx's `posedirs` buffer), `None` if absent.
    pub posedirs: Option<Tensor<2>>,
    /// (J, V) joint regressor.
    pub j_regressor: Tensor<2>,
    /// (V, J) skinning weights.
    pub weights: Tensor<2>,
    parents: Vec<i32>,
    num_betas: usize,
    num_expressions: usize,
}

impl BodyTensors {
    /// Uploads `model` to `device` (an autodiff device makes every tensor differentiable once
    /// marked with `require_grad`).
    pub fn new(model: &BodyModel, device: &Device) -> Self {
        let v = model.vertex_count();
        let dirs = |a: &ndarray::Array3<f32>| -> Option<Tensor<2>> {
            let k = a.shape()[2];
            (k > 0).then(|| {
                let flat = a
                    .view()
                    .into_shape_with_order((3 * v, k))
                    .expect("contiguous (V,3,K)");
                tensor_from_array::<2, _, _>(&flat.t(), device)
            })
        };
        BodyTensors {
            v_template: tensor_from_array(&model.v_template, device),
            shapedirs: dirs(&model.shapedirs),
            exprdirs: dirs(&model.exprdirs),
            posedirs: model.posedirs.as_ref().and_then(dirs),
            j_regressor: tensor_from_array(&model.j_regressor, device),
            weights: tensor_from_array(&model.weights, device),
            parents: model.parents.clone(),
            num_betas: model.num_betas(),
            num_expressions: model.num_expressions(),
        }
    }

    pub fn vertex_count(&self) -> usize {
        self.v_template.dims()[0]
    }
    pub fn joint_count(&self) -> usize {
        self.parents.len()
    }
    pub fn num_betas(&self) -> usize {
        self.num_betas
    }
    pub fn num_expressions(&self) -> usize {
        self.num_expressions
    }
    /// Parent of each joint (−1 for the root).
    pub fn parents(&self) -> &[i32] {
        &self.parents
    }
    pub fn device(&self) -> Device {
        self.v_template.device()
    }
}

/// Inputs of [`lbs`] for a batch of B frames.
#[derive(Debug, Clone)]
pub struct PoseBatch {
    /// (B, J, 3) axis-angle per joint, root first (smplx's `full_pose`).
    pub pose: Tensor<3>,
    /// (B, S) shape coefficients; `None` when the model has no shape space.
    pub betas: Option<Tensor<2>>,
    /// (B, E) expression coefficients; `None` when the model has no expression space.
    pub expression: Option<Tensor<2>>,
    /// (B, 3) translation added after skinning.
    pub transl: Tensor<2>,
}

impl PoseBatch {
    /// Packs per-frame parameters for `body`. Each pose must have the model's joint count;
    /// betas and expression are cut or zero-padded to the model's spaces.
    pub fn from_params(params: &[BodyParams], body: &BodyTensors) -> Result<Self> {
        let b = params.len();
        let j = body.joint_count();
        if b == 0 {
            return Err(Error::invalid("pose batch", "no frames"));
        }
        let device = body.device();
        let mut pose = Vec::with_capacity(b * j * 3);
        let (mut betas, mut expr, mut transl) = (Vec::new(), Vec::new(), Vec::new());
        for (i, p) in params.iter().enumerate() {
            if p.pose.joint_count() != j {
                return Err(Error::invalid(
                    "pose",
                    format!(
                        "frame {i} has {} joints, the model has {j}",
                        p.pose.joint_count()
                    ),
                ));
            }
            let full = p.pose.full_pose();
            if let Some(k) = full.iter().chain(&p.transl).position(|v| !v.is_finite()) {
                return Err(Error::invalid(
                    "pose",
                    format!("frame {i}: value {k} is not finite"),
                ));
            }
            pose.extend(full);
            betas.extend(fit_len(&p.betas, body.num_betas, "betas"));
            expr.extend(fit_len(&p.expression, body.num_expressions, "expression"));
            transl.extend_from_slice(&p.transl);
        }
        let coeffs = |v: Vec<f32>, n: usize| -> Result<Option<Tensor<2>>> {
            if v.iter().any(|x| !x.is_finite()) {
                return Err(Error::invalid("shape coefficients", "non-finite value"));
            }
            Ok((n > 0).then(|| Tensor::from_data(TensorData::new(v, [b, n]), &device)))
        };
        Ok(PoseBatch {
            pose: Tensor::from_data(TensorData::new(pose, [b, j, 3]), &device),
            betas: coeffs(betas, body.num_betas)?,
            expression: coeffs(expr, body.num_expressions)?,
            transl: Tensor::from_data(TensorData::new(transl, [b, 3]), &device),
        })
    }

    /// Frames `frames` of `seq` (already fitted to the model with [`BodySequence::for_model`]);
    /// an out-of-range frame is an error naming the sequence's file.
    pub fn from_sequence(
        seq: &BodySequence,
        frames: std::ops::Range<usize>,
        body: &BodyTensors,
    ) -> Result<Self> {
        let params = frames.map(|t| seq.frame(t)).collect::<Result<Vec<_>>>()?;
        PoseBatch::from_params(&params, body)
    }

    /// B frames of the rest pose (zero shape, expression and translation).
    pub fn rest(batch: usize, body: &BodyTensors) -> Self {
        let device = body.device();
        let j = body.joint_count();
        PoseBatch {
            pose: Tensor::zeros([batch, j, 3], &device),
            betas: (body.num_betas > 0).then(|| Tensor::zeros([batch, body.num_betas], &device)),
            expression: (body.num_expressions > 0)
                .then(|| Tensor::zeros([batch, body.num_expressions], &device)),
            transl: Tensor::zeros([batch, 3], &device),
        }
    }

    pub fn batch_size(&self) -> usize {
        self.pose.dims()[0]
    }
}

/// What [`lbs`] returns for a batch of B frames.
#[derive(Debug, Clone)]
pub struct LbsOutput {
    /// (B, V, 3) posed vertices, translation included.
    pub vertices: Tensor<3>,
    /// (B, J, 3) posed joints, translation included.
    pub joints: Tensor<3>,
    /// (B, J, 3) joints of the shaped rest body, `J_regressor · v_shaped`.
    pub rest_joints: Tensor<3>,
    /// (B, V, 3) shaped rest vertices with pose correctives, the points that get skinned.
    pub v_posed: Tensor<3>,
    /// Per-joint transforms; `transforms.skinning` (A_k) excludes the translation.
    pub transforms: JointTransforms,
    /// (B, 3) the translation added after skinning.
    pub transl: Tensor<2>,
}

impl LbsOutput {
    /// Skins arbitrary rest-space points with these frames' transforms:
    /// `x' = (Σ_k w_k A_k) · [x; 1] + transl` with `weights` (N, J) and `points` (B, N, 3)
    /// (a cloth template, Gaussians, ...). With the model's vertices and weights this is
    /// exactly [`LbsOutput::vertices`].
    pub fn skin(&self, weights: Tensor<2>, points: Tensor<3>) -> Tensor<3> {
        skin_points(&self.transforms.skinning, weights, points)
            + self.transl.clone().unsqueeze_dim(1)
    }
}

/// `(Σ_k w_vk A_k) · [x_v; 1]` for `a` (B, J, 4, 4), `weights` (N, J), `points` (B, N, 3).
fn skin_points(a: &Tensor<4>, weights: Tensor<2>, points: Tensor<3>) -> Tensor<3> {
    let [b, j, _, _] = a.dims();
    let n = weights.dims()[0];
    // Only the top three rows of A are needed.
    let a12 = a.clone().narrow(2, 0, 3).reshape([b, j, 12]);
    let t = weights
        .unsqueeze_dim::<3>(0)
        .matmul(a12)
        .reshape([b, n, 3, 4]); // (B, N, 3, 4)
    let rot = t.clone().narrow(3, 0, 3);
    let trans = t.narrow(3, 3, 1).reshape([b, n, 3]);
    // R·x as a broadcast product and a sum: far faster than N tiny 3×3 matmuls on CPU.
    (rot * points.unsqueeze_dim::<4>(2))
        .sum_dim(3)
        .reshape([b, n, 3])
        + trans
}

fn check_dims(what: &str, dims: &[usize], expected: &[usize]) -> Result<()> {
    if dims == expected {
        Ok(())
    } else {
        Err(Error::invalid(
            what,
            format!("shape {expected:?} expected, found {dims:?}"),
        ))
    }
}

/// Linear blend skinning, exactly as `smplx.lbs.lbs` followed by SMPL-X's `+ transl`:
///
/// 1. `v_shaped = T̄ + Σ_s β_s S_s + Σ_e ψ_e E_e`
/// 2. `J = 𝒥 · v_shaped`
/// 3. `R_k = Rodrigues(θ_k)`, `v_posed = v_shaped + P · vec(R_1 − I, …, R_{J−1} − I)`
/// 4. kinematic chain → `G_k`, `A_k = G_k · [I | −J_k]` ([`rigid_transforms`])
/// 5. `v = (Σ_k w_vk A_k) · [v_posed; 1] + transl`, posed joints `G_k[:3, 3] + transl`.
pub fn lbs(body: &BodyTensors, input: &PoseBatch) -> Result<LbsOutput> {
    let b = input.batch_size();
    let j = body.joint_count();
    let v = body.vertex_count();
    check_dims("pose", &input.pose.dims(), &[b, j, 3])?;
    check_dims("transl", &input.transl.dims(), &[b, 3])?;
    check_dims("weights", &body.weights.dims(), &[v, j])?;
    check_dims("J_regressor", &body.j_regressor.dims(), &[j, v])?;
    let mut v_shaped = body
        .v_template
        .clone()
        .unsqueeze_dim::<3>(0)
        .repeat_dim(0, b);
    for (what, coeffs, dirs, n) in [
        ("betas", &input.betas, &body.shapedirs, body.num_betas),
        (
            "expression",
            &input.expression,
            &body.exprdirs,
            body.num_expressions,
        ),
    ] {
        match (coeffs, dirs) {
            (Some(c), Some(d)) => {
                check_dims(what, &c.dims(), &[b, n])?;
                v_shaped = v_shaped + c.clone().matmul(d.clone()).reshape([b, v, 3]);
            }
            (None, None) => {}
            (Some(_), None) => {
                return Err(Error::invalid(
                    what,
                    "given, but the model has no such space",
                ));
            }
            (None, Some(_)) => {
                return Err(Error::invalid(
                    what,
                    format!("the model has {n} coefficients; pass a (B, {n}) tensor"),
                ));
            }
        }
    }
    let rest_joints = body
        .j_regressor
        .clone()
        .unsqueeze_dim::<3>(0)
        .matmul(v_shaped.clone()); // (B, J, 3)
    let rot = rodrigues(input.pose.clone().reshape([b * j, 3])).reshape([b, j, 3, 3]);
    let v_posed = match &body.posedirs {
        Some(pd) if j > 1 => {
            let ident = Tensor::<2>::eye(3, &body.device()).reshape([1, 1, 3, 3]);
            let feature = (rot.clone().narrow(1, 1, j - 1) - ident).reshape([b, 9 * (j - 1)]);
            v_shaped + feature.matmul(pd.clone()).reshape([b, v, 3])
        }
        _ => v_shaped,
    };
    let transforms = rigid_transforms(rot, rest_joints.clone(), &body.parents);
    let transl = input.transl.clone().unsqueeze_dim::<3>(1); // (B, 1, 3)
    let vertices =
        skin_points(&transforms.skinning, body.weights.clone(), v_posed.clone()) + transl.clone();
    let joints = transforms.posed_joints.clone() + transl;
    Ok(LbsOutput {
        vertices,
        joints,
        rest_joints,
        v_posed,
        transforms,
        transl: input.transl.clone(),
    })
}

/// The (B, N, 3) tensor's frame `b` as points.
pub fn tensor_points(t: &Tensor<3>, b: usize) -> Result<Vec<glam::Vec3>> {
    let [_, n, _] = t.dims();
    let flat: Vec<f32> = t
        .clone()
        .narrow(0, b, 1)
        .into_data()
        .try_into_vec_as()
        .map_err(|e| Error::invalid("tensor readback", format!("{e:?}")))?;
    Ok((0..n)
        .map(|i| glam::Vec3::new(flat[3 * i], flat[3 * i + 1], flat[3 * i + 2]))
        .collect())
}

/// Poses `model` with `params` and returns the posed surface (one-frame [`lbs`]).
pub fn posed_mesh(
    model: &BodyModel,
    params: &BodyParams,
    device: &Device,
) -> Result<crate::geometry::Mesh> {
    let body = BodyTensors::new(model, device);
    let batch = PoseBatch::from_params(std::slice::from_ref(params), &body)?;
    let out = lbs(&body, &batch)?;
    crate::geometry::Mesh::new(tensor_points(&out.vertices, 0)?, model.faces.clone())
}
