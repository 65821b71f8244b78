//! The synthetic capture generator (`pica synth`, issue #5): a textured CC0 body wearing a
//! simulated garment, moving through a training and a held-out motion, rendered from rings of
//! cameras into the ActorsHQ layout, with the ground truth real captures never have.
//!
//! Pipeline ([`generate`]): [`subject`] (body, decimation, shape `subject.betas`, textures,
//! garment fitted to the shaped body: the procedural [`flared`] skirt by default, the
//! sleeveless [`top`], or an OBJ such as the CC0 helper skirt) → procedural motions
//! ([`crate::synth::motion::generate_with_betas`], both from the rest pose, on the shaped
//! skeleton, carrying the betas) → LBS-posed (shaped) body and
//! the implicit cloth solver on it ([`simulate`]) → camera rings fitted to the subject ([`rig`])
//! → rasterized RGB / masks / cloth masks ([`render`]) → files ([`output`], [`ground_truth`]).
//!
//! Output folder (the avatar trainer relies on exactly this):
//! ```text
//! DIR/calibration.csv  rgbs/ masks/ cloth_masks/  smpl_params.npz (noisy as configured)
//! DIR/body_model.npz             the body actually used (after decimation, unshaped: the
//!                                subject's shape is the `betas` of smpl_params.npz)
//! DIR/garment_template.obj       the garment rest mesh in canonical space, around the shaped
//!                                rest body (cloth vertex order)
//! DIR/synth.json                 config, seed, counts, timings, penetration figures
//! DIR/ground_truth/smpl_params.npz  cloth.npz  garment_rest.obj  material.json
//! DIR/ground_truth/heldout/      a capture folder of the held-out motion (a camera subset)
//!                                with its own ground_truth/cloth.npz
//! ```
//! Same config and seed give byte-identical files, except the `timings` entry of `synth.json`.

pub mod config;
pub mod flared;
pub mod ground_truth;
pub mod output;
pub mod render;
pub mod rig;
pub mod simulate;
pub mod subject;
pub mod top;
pub mod tube;

pub use config::SynthConfig;
pub use output::{SynthReport, generate};
