//! Cameras and multi-view captures.

pub mod calibration;
mod camera;

pub use calibration::Calibration;
pub use camera::Camera;
