//! Synthetic captures with ground truth (issue #5): procedural textures and an independent
//! textured-triangle rasterizer that renders ground-truth images, masks and clothing labels.

pub mod motion;
pub mod raster;
pub mod texture;
