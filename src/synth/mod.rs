//! Synthetic captures with ground truth (issue #5): procedural textures, an independent
//! textured-triangle rasterizer that renders ground-truth images, masks and clothing labels,
//! procedural motions, and the capture generator that puts them together (`pica synth`).

pub mod capture;
pub mod motion;
pub mod raster;
pub mod texture;
