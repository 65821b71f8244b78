//! Parametric body models (SMPL-X layout, generic in joint and blend-shape counts).

mod model;

pub use model::BodyModel;
