//! The double-layer avatar (PICA §3.1–3.2): mesh-aligned Gaussians on a body and a clothing
//! mesh, non-rigid MLP deformation + LBS with trained body parameters and clothing skinning
//! weights, a pose- and time-conditioned colour MLP (or SH colours), and the geometry
//! regularisers of the training loss.
//!
//! * [`MeshGaussians`] — one layer's Gaussians from its posed vertices (GaMeS frames, eq. 1).
//! * [`Deformer`] / [`NonRigid`] — `Δp = f_part(γ(p), h_t)`.
//! * [`FrameParams`] — per-frame pose and translation, shared β.
//! * [`ClothSkinning`] — clothing weights as a softmax of logits.
//! * [`ColorNet`], [`PoseProjection`] — appearance (eq. color) with Animatable Gaussians' PCA
//!   pose code.
//! * [`regularizers`] — Laplacian, normal consistency, collision, distance, edge strain.
//! * [`file`](mod@file) — portable avatar files (one `.npz`: `pica avatar export`, `pica tryon --garment FILE`).
//! * [`Avatar`] — ties them together: `render`, `render_pose`, `regularizers`,
//!   `grouped_grads`, `posed_meshes`, checkpoints.
//!
//! # Choices where the paper is silent
//! * Scales: `s2, s3 = exp(σ)` of learned log-scales (3DGS), initialised to `scale_init / √k`
//!   so the k Gaussians of a face tile it; ε = `flat_scale` (1e-4 m) along the normal.
//!   Opacity `sigmoid(o)`, initialised to 0.9 (a surface is opaque; the sparsity loss pushes
//!   to 0 or 1). The barycentrics are the fixed spread layout (same on every face).
//! * Body posing: the trained canonical vertices replace the template inside LBS; joints and
//!   the shape / pose-corrective offsets come from the body model with the trained β, so the
//!   skeleton does not drift with the vertices. Clothing has no blend shapes.
//! * Clothing weights: unrestricted softmax of logits `ln max(w⁰, 1e-8)`, `w⁰` the nearest body
//!   vertex's weights (PICA) or their mean over Gaussian samples around the vertex
//!   (`[avatar.skinning] transfer = "smoothed"`, for loose garments; [`skinning`]).
//! * Non-rigid MLPs: input γ(p⁰) of the initial canonical position (NeRF encoding, L = 4) and
//!   the frame latent `h_t` (shared with the colour MLP); zero-initialised output, so `Δp = 0`
//!   at the start; 2 hidden layers of 64 by default.
//! * Colour: the pose code is the PCA code of the non-root joint rotations with unit variance
//!   per component; annealing multiplies code and latent by a linear ramp of `progress` from
//!   `anneal_start` (0.1) to `anneal_end` (0.5).
//! * Novel poses: `h_t` = mean trained latent, pose code clamped to the training range, trained
//!   β, annealing weight 1.
//! * Regularisers: Laplacian of the offsets from the initial mesh, on `p + Δp_t`; normal
//!   consistency on `p + Δp_t`; collision on the posed meshes with area-weighted body vertex
//!   normals; distance = body-vertex drift + body-parameter drift of frame t. Weights λ are
//!   the trainer's.

pub mod clothing_cut;
mod color;
mod config;
mod deformer;
pub mod file;
mod frame_params;
mod mesh_gaussians;
mod mlp;
mod model;
mod pose_code;
pub mod quaternion;
pub mod regularizers;
pub mod skinning;
pub mod template;

pub use color::{ColorNet, sh_colors, sh_feature_dims};
pub use config::{AvatarConfig, ColorMode, LaplacianKind};
pub use deformer::{Deformer, NonRigid, NonRigidShape, positional_encoding};
pub use frame_params::FrameParams;
pub use mesh_gaussians::{GaussianInit, Layer, LayerGaussians, MeshGaussians};
pub use mlp::{ConditionedMlp, Dense, MlpShape};
pub use model::{
    Avatar, AvatarInit, AvatarRender, GarmentAppearance, ParamGroup, PosedMeshes, RenderTimings,
    param_ids,
};
pub use pose_code::{PoseProjection, symmetric_eigen};
pub use regularizers::Regularizers;
pub use skinning::{ClothSkinning, SkinningConfig, SkinningTransfer, transfer_weights};
