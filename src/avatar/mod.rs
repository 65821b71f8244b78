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
//! * [`regularizers`] — Laplacian, normal consistency, collision, distance.
//! * [`Avatar`] — ties them together: `render`, `render_pose`, `regularizers`,
//!   `grouped_grads`, `posed_meshes`.

mod color;
mod config;
mod deformer;
mod frame_params;
mod mesh_gaussians;
mod mlp;
mod model;
mod pose_code;
pub mod quaternion;
pub mod regularizers;
mod skinning;

pub use color::{ColorNet, sh_colors, sh_feature_dims};
pub use config::{AvatarConfig, ColorMode, LaplacianKind};
pub use deformer::{Deformer, NonRigid, NonRigidShape, positional_encoding};
pub use frame_params::FrameParams;
pub use mesh_gaussians::{GaussianInit, Layer, LayerGaussians, MeshGaussians};
pub use mlp::{ConditionedMlp, Dense, MlpShape};
pub use model::{Avatar, AvatarInit, AvatarRender, ParamGroup, PosedMeshes, param_ids};
pub use pose_code::{PoseProjection, symmetric_eigen};
pub use regularizers::Regularizers;
pub use skinning::ClothSkinning;
