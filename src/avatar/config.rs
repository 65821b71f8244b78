//! `[avatar]`: the double-layer avatar's representation, deformation and appearance settings.

use super::regularizers::{CollisionGradient, CollisionPairing, StrainRest};
use super::skinning::SkinningConfig;
use crate::config::{Checker, ConfigError, Validate};
use crate::splat::CpuSimd;
use serde::{Deserialize, Serialize};

/// How Gaussian colours are computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum ColorMode {
    /// PICA eq. (color): `c_i = sigmoid(MLP(f_i, θ̂, h_t, R_iᵀ d))`.
    #[default]
    Mlp,
    /// The ablation: per-Gaussian spherical harmonics of degree [`AvatarConfig::sh_degree`],
    /// evaluated at the canonicalised view direction `R_iᵀ d`.
    Sh,
}

/// Which mesh Laplacian the Laplacian regulariser applies (to the offsets from the initial mesh).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum LaplacianKind {
    /// `(L x)_i = (1/d_i) Σ_{j∈N(i)} x_j − x_i`.
    #[default]
    Uniform,
    /// Cotangent weights of the initial mesh, `(L x)_i = Σ_j w_ij (x_j − x_i)`, divided by the
    /// initial barycentric vertex area (the discrete Laplace–Beltrami operator).
    Cotangent,
}

/// The `[avatar]` table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AvatarConfig {
    /// Gaussians per face (PICA §3.4: 13), using the fixed spread layout.
    pub points_per_face: usize,
    /// Use the clothing layer when the init provides a clothing template (false = the
    /// single-layer ablation).
    pub double_layer: bool,
    /// The normal-axis scale ε of the flat Gaussians, metres.
    pub flat_scale: f32,
    /// Initial in-plane scale factors `s2 = s3 = scale_init / √k` (so the k Gaussians of a face
    /// together cover it); the learned parameter is `ln s`.
    pub scale_init: f32,
    /// Initial opacity (stored as its logit).
    pub opacity_init: f32,
    /// Per-Gaussian feature width for the colour MLP (ignored in SH mode).
    pub feature_dims: usize,
    pub color: ColorMode,
    /// SH degree (0..=3) in SH mode.
    pub sh_degree: u32,
    /// Hidden width and number of hidden layers of the colour MLP.
    pub color_hidden: usize,
    pub color_layers: usize,
    /// Dimension of the PCA pose code (Animatable Gaussians' pose projection); capped by the
    /// rank of the training poses.
    pub pose_code_dims: usize,
    /// Dimension of the per-frame latent code h_t.
    pub latent_dims: usize,
    /// Annealing of the colour MLP's pose and latent inputs: their weight ramps linearly from 0
    /// at `progress = anneal_start` to 1 at `progress = anneal_end`.
    pub anneal_start: f32,
    pub anneal_end: f32,
    /// Non-rigid deformation MLPs: hidden width, hidden layers, positional-encoding frequencies.
    pub deform_hidden: usize,
    pub deform_layers: usize,
    pub deform_frequencies: usize,
    pub laplacian: LaplacianKind,
    /// `[avatar.skinning]`: how the clothing layer's skinning weights are initialised from the
    /// body's (nearest vertex, or smoothed over a neighbourhood for loose garments).
    pub skinning: SkinningConfig,
    /// ε of the collision penalty `max(ε − d_i, 0)^power`, metres.
    pub collision_margin: f32,
    /// How the collision penalty pairs a clothing vertex with the body: `"nearest_vertex"`
    /// (PICA's equation) or `"closest_point"` (the exact signed distance to the body surface).
    pub collision_pairing: CollisionPairing,
    /// Exponent of the collision penalty (PICA: 3). Lower powers keep a gradient at millimetre
    /// depths (3 ε² at the surface for the cube, 2 ε for the square).
    pub collision_power: i32,
    /// Which layers the collision penalty moves: `"both"` (PICA's equation) or `"clothing"`
    /// (the body held fixed in the term).
    pub collision_gradient: CollisionGradient,
    /// The rest lengths of the clothing's edge-strain term (`loss.strain`): `"first-frame"`
    /// (the initial clothing posed at the first training frame) or `"canonical"`.
    pub strain_rest: StrainRest,
    /// Seed of the random initialisation (MLP weights, features, latents).
    pub init_seed: u64,
    /// SIMD lane groups in the CPU rasterizer: `"auto"` (8-wide AVX2 where the CPU has it) or
    /// `"off"` (the scalar path, bit-identical on every machine). Ignored on wgpu.
    pub cpu_simd: CpuSimd,
}

impl Default for AvatarConfig {
    fn default() -> Self {
        Self {
            points_per_face: crate::geometry::DEFAULT_POINTS_PER_FACE,
            double_layer: true,
            flat_scale: 1e-4,
            scale_init: 1.0,
            opacity_init: 0.9,
            feature_dims: 32,
            color: ColorMode::Mlp,
            sh_degree: 3,
            color_hidden: 64,
            color_layers: 2,
            pose_code_dims: 16,
            latent_dims: 16,
            anneal_start: 0.1,
            anneal_end: 0.5,
            deform_hidden: 64,
            deform_layers: 2,
            deform_frequencies: 4,
            laplacian: LaplacianKind::Uniform,
            skinning: SkinningConfig::default(),
            collision_margin: 0.002,
            collision_pairing: CollisionPairing::NearestVertex,
            collision_power: 3,
            collision_gradient: CollisionGradient::Both,
            strain_rest: StrainRest::FirstFrame,
            init_seed: 0,
            cpu_simd: CpuSimd::Auto,
        }
    }
}

impl AvatarConfig {
    /// The annealing weight of the colour MLP's pose and latent inputs at `progress ∈ [0, 1]`:
    /// `clamp((progress − start) / (end − start), 0, 1)` (a step at `start` when `end = start`).
    pub fn anneal_weight(&self, progress: f32) -> f32 {
        let span = self.anneal_end - self.anneal_start;
        if span <= 0.0 {
            return if progress >= self.anneal_start {
                1.0
            } else {
                0.0
            };
        }
        ((progress - self.anneal_start) / span).clamp(0.0, 1.0)
    }
}

impl Validate for AvatarConfig {
    fn validate(&self, check: &mut Checker) -> Result<(), ConfigError> {
        check.range(
            "points_per_face",
            self.points_per_face,
            1,
            crate::geometry::MAX_LAYOUT_POINTS,
        )?;
        check.positive("flat_scale", self.flat_scale as f64)?;
        check.positive("scale_init", self.scale_init as f64)?;
        if !(self.opacity_init > 0.0 && self.opacity_init < 1.0) {
            return Err(check.error("opacity_init", "a value in (0, 1)", self.opacity_init));
        }
        check.range("feature_dims", self.feature_dims, 1, 1024)?;
        check.range("sh_degree", self.sh_degree, 0, 3)?;
        check.range("color_hidden", self.color_hidden, 1, 4096)?;
        check.range("color_layers", self.color_layers, 0, 16)?;
        check.range("pose_code_dims", self.pose_code_dims, 0, 1024)?;
        check.range("latent_dims", self.latent_dims, 0, 1024)?;
        check.range("anneal_start", self.anneal_start, 0.0, 1.0)?;
        check.range("anneal_end", self.anneal_end, self.anneal_start, 1.0)?;
        check.range("deform_hidden", self.deform_hidden, 1, 4096)?;
        check.range("deform_layers", self.deform_layers, 0, 16)?;
        check.range("deform_frequencies", self.deform_frequencies, 0, 16)?;
        check.nested("skinning", &self.skinning)?;
        check.range("collision_power", self.collision_power, 1, 4)?;
        if !(self.collision_margin.is_finite() && self.collision_margin >= 0.0) {
            return Err(check.error(
                "collision_margin",
                "a finite value ≥ 0 (metres)",
                self.collision_margin,
            ));
        }
        Ok(())
    }
}
