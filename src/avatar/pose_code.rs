//! Animatable Gaussians' pose projection (Li et al. 2024, §3.4 "pose projection"): PCA of the
//! training poses, so the colour MLP sees a low-dimensional code, and a novel pose is projected
//! onto the training-pose subspace instead of being extrapolated.
//!
//! A pose is the flattened axis-angle of the non-root joints `θ ∈ ℝ^{3(J−1)}` (the global
//! orientation does not change appearance). With the training mean `μ`, the top `K` principal
//! directions `v_k` and their standard deviations `σ_k`, the code is
//! `z_k = (θ − μ)·v_k / σ_k` (unit variance over the training set). Novel-pose codes are
//! clamped to the range the training codes span ([`PoseProjection::clamp_novel`]).

use crate::{Error, Result};
use burn::tensor::{Device, Tensor, TensorData};

/// Eigenvalues below `RELATIVE_RANK_TOL · λ_max` count as zero (rank deficiency).
const RELATIVE_RANK_TOL: f64 = 1e-8;

/// The PCA pose projection. Built once from the training poses; constant afterwards.
#[derive(Debug, Clone)]
pub struct PoseProjection {
    dims: usize,
    mean: Vec<f32>,
    /// `K` unit directions of length `dims`.
    basis: Vec<Vec<f32>>,
    std: Vec<f32>,
    code_min: Vec<f32>,
    code_max: Vec<f32>,
    /// `[1, dims]` and `[dims, K]` (`v_k / σ_k` as columns), for [`Self::code_tensor`].
    mean_t: Option<Tensor<2>>,
    proj_t: Option<Tensor<2>>,
}

impl PoseProjection {
    /// PCA of `poses` (one row of `dims` values per training frame) keeping at most `max_dims`
    /// components (fewer when the poses span fewer dimensions).
    pub fn fit(poses: &[Vec<f32>], max_dims: usize, device: &Device) -> Result<Self> {
        let t = poses.len();
        let dims = poses.first().map_or(0, Vec::len);
        if t == 0 || poses.iter().any(|p| p.len() != dims) {
            return Err(Error::invalid(
                "pose projection",
                "needs at least one training pose, all of the same length",
            ));
        }
        let mean: Vec<f64> = (0..dims)
            .map(|d| poses.iter().map(|p| p[d] as f64).sum::<f64>() / t as f64)
            .collect();
        let centred: Vec<Vec<f64>> = poses
            .iter()
            .map(|p| p.iter().zip(&mean).map(|(&x, m)| x as f64 - m).collect())
            .collect();
        // Eigen-decompose the smaller of the Gram matrix X Xᵀ (T×T) and the scatter Xᵀ X (D×D).
        let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
        let mut pairs: Vec<(f64, Vec<f64>)> = if t <= dims {
            let g: Vec<Vec<f64>> = (0..t)
                .map(|i| (0..t).map(|j| dot(&centred[i], &centred[j])).collect())
                .collect();
            let (vals, vecs) = symmetric_eigen(g);
            vals.into_iter()
                .zip(vecs)
                .map(|(l, u)| {
                    // v = Xᵀ u / √λ is the unit scatter eigenvector for λ.
                    let v: Vec<f64> = (0..dims)
                        .map(|d| (0..t).map(|i| centred[i][d] * u[i]).sum::<f64>())
                        .collect();
                    (l, v)
                })
                .collect()
        } else {
            let s: Vec<Vec<f64>> = (0..dims)
                .map(|a| {
                    (0..dims)
                        .map(|b| centred.iter().map(|r| r[a] * r[b]).sum())
                        .collect()
                })
                .collect();
            let (vals, vecs) = symmetric_eigen(s);
            vals.into_iter().zip(vecs).collect()
        };
        pairs.sort_by(|a, b| b.0.total_cmp(&a.0));
        let lmax = pairs.first().map_or(0.0, |p| p.0);
        let mut basis = Vec::new();
        let mut std = Vec::new();
        for (l, v) in pairs.into_iter().take(max_dims) {
            if !(l > RELATIVE_RANK_TOL * lmax && l > 1e-12) {
                break;
            }
            let norm = dot(&v, &v).sqrt();
            basis.push(v.iter().map(|x| (x / norm) as f32).collect::<Vec<f32>>());
            std.push(((l / t as f64).sqrt()) as f32);
        }
        let mut proj = PoseProjection {
            dims,
            mean: mean.iter().map(|&m| m as f32).collect(),
            basis,
            std,
            code_min: Vec::new(),
            code_max: Vec::new(),
            mean_t: None,
            proj_t: None,
        };
        let k = proj.code_dims();
        let codes: Vec<Vec<f32>> = poses.iter().map(|p| proj.project(p)).collect();
        proj.code_min = (0..k)
            .map(|c| codes.iter().map(|z| z[c]).fold(f32::INFINITY, f32::min))
            .collect();
        proj.code_max = (0..k)
            .map(|c| codes.iter().map(|z| z[c]).fold(f32::NEG_INFINITY, f32::max))
            .collect();
        if k > 0 {
            proj.mean_t = Some(Tensor::from_data(
                TensorData::new(proj.mean.clone(), [1, dims]),
                device,
            ));
            let mut m = vec![0f32; dims * k];
            for (c, (v, s)) in proj.basis.iter().zip(&proj.std).enumerate() {
                for d in 0..dims {
                    m[d * k + c] = v[d] / s;
                }
            }
            proj.proj_t = Some(Tensor::from_data(TensorData::new(m, [dims, k]), device));
        }
        Ok(proj)
    }

    /// Pose length `3(J − 1)`.
    pub fn pose_dims(&self) -> usize {
        self.dims
    }
    /// Code length `K`.
    pub fn code_dims(&self) -> usize {
        self.basis.len()
    }
    /// Standard deviation of each component over the training poses.
    pub fn component_std(&self) -> &[f32] {
        &self.std
    }

    /// `z_k = (θ − μ)·v_k / σ_k`.
    pub fn project(&self, pose: &[f32]) -> Vec<f32> {
        self.basis
            .iter()
            .zip(&self.std)
            .map(|(v, s)| {
                pose.iter()
                    .zip(&self.mean)
                    .zip(v)
                    .map(|((p, m), b)| (p - m) * b)
                    .sum::<f32>()
                    / s
            })
            .collect()
    }

    /// `μ + Σ_k z_k σ_k v_k`, the pose a code stands for.
    pub fn reconstruct(&self, code: &[f32]) -> Vec<f32> {
        let mut out = self.mean.clone();
        for ((v, s), z) in self.basis.iter().zip(&self.std).zip(code) {
            for (o, b) in out.iter_mut().zip(v) {
                *o += z * s * b;
            }
        }
        out
    }

    /// `code` clamped per component to the training codes' range (novel poses).
    pub fn clamp_novel(&self, code: &[f32]) -> Vec<f32> {
        code.iter()
            .zip(self.code_min.iter().zip(&self.code_max))
            .map(|(z, (lo, hi))| z.clamp(*lo, *hi))
            .collect()
    }

    /// The code of `pose [1, dims]` on tensors (differentiable in the pose); `None` when K = 0.
    pub fn code_tensor(&self, pose: Tensor<2>) -> Option<Tensor<2>> {
        let (m, p) = (self.mean_t.as_ref()?, self.proj_t.as_ref()?);
        Some((pose - m.clone()).matmul(p.clone()))
    }
}

/// Eigenvalues and unit eigenvectors of a symmetric matrix by cyclic Jacobi rotations (exact to
/// ~1e-12 relative for the sizes here, ≤ a few hundred).
pub fn symmetric_eigen(mut a: Vec<Vec<f64>>) -> (Vec<f64>, Vec<Vec<f64>>) {
    let n = a.len();
    let mut v: Vec<Vec<f64>> = (0..n)
        .map(|i| (0..n).map(|j| if i == j { 1.0 } else { 0.0 }).collect())
        .collect();
    let frob: f64 = a.iter().flatten().map(|x| x * x).sum::<f64>().sqrt();
    for _sweep in 0..100 {
        let off: f64 = (0..n)
            .flat_map(|i| (0..n).filter(move |&j| j != i).map(move |j| (i, j)))
            .map(|(i, j)| a[i][j] * a[i][j])
            .sum::<f64>()
            .sqrt();
        if off <= 1e-14 * frob.max(1e-300) {
            break;
        }
        for p in 0..n {
            for q in p + 1..n {
                let apq = a[p][q];
                if apq.abs() <= 1e-300 {
                    continue;
                }
                let theta = (a[q][q] - a[p][p]) / (2.0 * apq);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let t = if theta == 0.0 { 1.0 } else { t };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for row in a.iter_mut() {
                    let (akp, akq) = (row[p], row[q]);
                    row[p] = c * akp - s * akq;
                    row[q] = s * akp + c * akq;
                }
                let (row_p, row_q) = (a[p].clone(), a[q].clone());
                for (k, (apk, aqk)) in row_p.into_iter().zip(row_q).enumerate() {
                    a[p][k] = c * apk - s * aqk;
                    a[q][k] = s * apk + c * aqk;
                }
                for row in v.iter_mut() {
                    let (vkp, vkq) = (row[p], row[q]);
                    row[p] = c * vkp - s * vkq;
                    row[q] = s * vkp + c * vkq;
                }
            }
        }
    }
    let vals = (0..n).map(|i| a[i][i]).collect();
    let vecs = (0..n).map(|j| (0..n).map(|i| v[i][j]).collect()).collect();
    (vals, vecs)
}
