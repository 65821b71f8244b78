//! Cameras and multi-view captures.

pub mod calibration;
mod camera;
pub mod image_io;
pub mod layout;
pub mod options;
pub mod reader;
pub mod split;
pub mod writer;

pub use calibration::Calibration;
pub use camera::Camera;
pub use options::{CameraId, CaptureOptions, FrameRange, HeaderCheck, SplitSpec};
pub use reader::{Capture, CaptureCamera, Split, View};
pub use writer::{CaptureWriter, RgbFormat};
