//! Appearance (PICA §3.2 "Appearance"): the colour MLP of eq. (color),
//! `c_i = sigmoid(f_color(f_i, θ̂, h_t, R_iᵀ d))`, and the SH alternative for the ablation.
//!
//! * `f_i`: the Gaussian's learned feature vector.
//! * `θ̂`: the PCA pose code of the frame's body pose ([`super::PoseProjection`]).
//! * `h_t`: the learned per-frame latent.
//! * `d' = R_iᵀ d`: the unit view direction `d` from the camera centre to the Gaussian, in the
//!   Gaussian's own frame (PhysGaussian's canonicalisation), so colours follow the surface as
//!   it rotates.
//!
//! Annealing: θ̂ and h_t enter multiplied by a weight `w(progress)` that ramps from 0 to 1
//! ([`super::AvatarConfig::anneal_weight`]); early in training the MLP therefore learns a
//! pose- and time-independent colour and only later explains the residual with pose and time,
//! which is what keeps it from overfitting the frame codes (the paper's "annealing strategy").

use super::mlp::{ConditionedMlp, MlpShape};
use crate::splat::sh::{ShDegree, sh_to_rgb_tensor};
use crate::{Error, Result};
use burn::module::Module;
use burn::tensor::activation::sigmoid;
use burn::tensor::{Device, Tensor};
use rand::rngs::StdRng;

/// The colour MLP.
#[derive(Module, Debug)]
pub struct ColorNet {
    pub mlp: ConditionedMlp,
    feature_dims: usize,
    pose_dims: usize,
    latent_dims: usize,
}

impl ColorNet {
    pub fn new(
        feature_dims: usize,
        pose_dims: usize,
        latent_dims: usize,
        hidden: usize,
        layers: usize,
        rng: &mut StdRng,
        device: &Device,
    ) -> Self {
        let shape = MlpShape {
            d_points: vec![feature_dims, 3],
            d_cond: pose_dims + latent_dims,
            hidden,
            layers,
            d_out: 3,
            zero_output: false,
        };
        Self {
            mlp: ConditionedMlp::new(shape, rng, device),
            feature_dims,
            pose_dims,
            latent_dims,
        }
    }

    /// RGB `[N, 3]` in (0, 1) from `features [N, F]`, canonical view directions `dirs [N, 3]`,
    /// the pose code `[1, K]` and latent `[1, E]` (each `None` when its width is 0), and the
    /// annealing weight.
    pub fn forward(
        &self,
        features: Tensor<2>,
        dirs: Tensor<2>,
        pose_code: Option<Tensor<2>>,
        latent: Option<Tensor<2>>,
        anneal: f32,
    ) -> Result<Tensor<2>> {
        let [n, f] = features.dims();
        if f != self.feature_dims || dirs.dims() != [n, 3] {
            return Err(Error::invalid(
                "colour MLP input",
                format!(
                    "features [N, {}] and directions [N, 3], got {:?} and {:?}",
                    self.feature_dims,
                    features.dims(),
                    dirs.dims()
                ),
            ));
        }
        let check = |what: &str, t: &Option<Tensor<2>>, want: usize| match t {
            Some(t) if t.dims() != [1, want] => Err(Error::invalid(
                "colour MLP input",
                format!("{what} must be [1, {want}], got {:?}", t.dims()),
            )),
            None if want > 0 => Err(Error::invalid(
                "colour MLP input",
                format!("{what} of width {want} missing"),
            )),
            _ => Ok(()),
        };
        check("pose code", &pose_code, self.pose_dims)?;
        check("latent", &latent, self.latent_dims)?;
        let cond: Vec<Tensor<2>> = pose_code.into_iter().chain(latent).collect();
        let cond = (!cond.is_empty()).then(|| Tensor::cat(cond, 1).mul_scalar(anneal));
        Ok(sigmoid(self.mlp.forward(vec![features, dirs], cond)?))
    }
}

/// Feature width that holds SH coefficients of `degree` (`3 (l+1)²`, laid out `[k][rgb]`).
pub fn sh_feature_dims(degree: ShDegree) -> usize {
    3 * degree.num_coeffs()
}

/// The SH ablation: `rgb = max(0, 0.5 + Σ_k c_k Y_k(d'))` with the coefficients stored as the
/// Gaussians' features `[N, 3 (l+1)²]` and `d'` the canonical view direction.
pub fn sh_colors(degree: ShDegree, features: Tensor<2>, dirs: Tensor<2>) -> Result<Tensor<2>> {
    let [n, f] = features.dims();
    let k = degree.num_coeffs();
    if f != 3 * k {
        return Err(Error::invalid(
            "SH features",
            format!(
                "[N, {}] for degree {}, got [{n}, {f}]",
                3 * k,
                degree.value()
            ),
        ));
    }
    sh_to_rgb_tensor(degree, features.reshape([n, k, 3]), dirs)
}
