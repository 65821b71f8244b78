//! Parametric body models (SMPL-X layout, generic in joint and blend-shape counts).

pub mod makehuman;
mod model;

pub use model::BodyModel;
