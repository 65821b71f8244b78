//! Outputs a user opens elsewhere: 3DGS `.ply` Gaussian clouds and PNG images.

pub mod gaussian_cloud;
pub mod gaussian_ply;
pub mod png;

pub use gaussian_cloud::GaussianCloud;
pub use gaussian_ply::{read_gaussian_ply, write_gaussian_ply};
pub use png::write_png_rgb;
