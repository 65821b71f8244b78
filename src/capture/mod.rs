//! Cameras and multi-view captures.

mod camera;

pub use camera::Camera;
