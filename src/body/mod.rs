//! Parametric body models (SMPL-X layout, generic in joint and blend-shape counts): the model,
//! per-frame and per-sequence parameters, differentiable linear blend skinning, and loaders for
//! Animatable Gaussians `smpl_params.npz` and AMASS motions.

pub mod amass;
pub mod kinematics;
pub mod lbs;
pub mod makehuman;
mod model;
pub mod motion;
pub mod motion_file;
pub mod params;
pub mod rotation;
mod sequence_file;
pub mod smpl_params;

pub use amass::{AmassMotion, TARGET_FPS};
pub use kinematics::{JointTransforms, rigid_transforms};
pub use lbs::{BodyTensors, LbsOutput, PoseBatch, lbs, posed_mesh};
pub use model::BodyModel;
pub use motion::Resampling;
pub use motion_file::{MotionFormat, detect_format, load_motion};
pub use params::{BodyParams, BodySequence, JointLayout, Pose};
pub use rotation::rodrigues;
pub use smpl_params::load_smpl_params;
