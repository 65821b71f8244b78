//! Parametric body models (SMPL-X layout, generic in joint and blend-shape counts): the model,
//! per-frame and per-sequence parameters, differentiable linear blend skinning, and loaders for
//! Animatable Gaussians `smpl_params.npz`, AMASS motions and pica's own motion files, with
//! retargeting of SMPL-family motions onto other skeletons (the shipped MakeHuman bodies).
//!
//! Typical use: `let seq = load_motion(path, &model)?;` then
//! `let body = BodyTensors::new(&model, &device);`
//! `let out = lbs(&body, &PoseBatch::from_sequence(&seq, 0..seq.frame_count(), &body)?)?;`
//! — `out.vertices`, `out.joints`, `out.transforms` (per-joint `G_k`, `A_k`), `out.skin(..)`
//! for other points (cloth, Gaussians) skinned with the same transforms.

pub mod amass;
pub mod kinematics;
pub mod lbs;
pub mod makehuman;
mod model;
pub mod motion;
pub mod motion_file;
pub mod params;
pub mod retarget;
pub mod rotation;
mod sequence_file;
pub mod skinning_transfer;
pub mod smpl_params;

pub use amass::{AmassMotion, TARGET_FPS};
pub use kinematics::{JointTransforms, joint_depths, rigid_transforms, world_transforms_by_depth};
pub use lbs::{BodyTensors, LbsOutput, PoseBatch, lbs, posed_mesh};
pub use model::BodyModel;
pub use motion::Resampling;
pub use motion_file::{MotionFormat, detect_format, load_motion};
pub use params::{BodyParams, BodySequence, JointLayout, Pose};
pub use retarget::Retarget;
pub use rotation::rodrigues;
pub use skinning_transfer::{nearest_skinning_weights, smoothed_skinning_weights};
pub use smpl_params::load_smpl_params;
