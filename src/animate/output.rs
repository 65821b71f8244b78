//! What `pica animate` writes besides the meshes: 8-bit frames, an animated GIF (the `image`
//! crate's encoder) and the orbit camera.

use crate::capture::Camera;
use crate::export::png::to_u8;
use crate::{Error, Result};
use glam::Vec3;
use image::codecs::gif::{GifEncoder, Repeat};
use image::{Delay, Frame, RgbImage, RgbaImage};
use ndarray::Array3;
use std::path::Path;

/// An 8-bit image of a linear `[0, 1]` render `[H, W, 3]`.
pub fn rgb8(image: &Array3<f32>) -> Result<RgbImage> {
    let (h, w, c) = image.dim();
    if c != 3 {
        return Err(Error::invalid(
            "frame",
            format!("an [H, W, 3] image, got {c} channels"),
        ));
    }
    let bytes: Vec<u8> = image.iter().map(|&v| to_u8(v)).collect();
    RgbImage::from_raw(w as u32, h as u32, bytes)
        .ok_or_else(|| Error::invalid("frame", "a buffer matching the image size"))
}

/// Writes `frames` as a looping GIF at `fps` (frame delay `1000 / fps` ms, as GIF's 10 ms
/// ticks allow), atomically. Errors on no frames, frames of different sizes or a bad rate.
pub fn write_gif(path: &Path, frames: &[RgbImage], fps: f64) -> Result<()> {
    let first = frames
        .first()
        .ok_or_else(|| Error::invalid("GIF", "no frames to write"))?;
    if !(fps.is_finite() && fps > 0.0) {
        return Err(Error::invalid(
            "GIF",
            format!("a positive frame rate, got {fps}"),
        ));
    }
    if let Some(i) = frames
        .iter()
        .position(|f| f.dimensions() != first.dimensions())
    {
        return Err(Error::invalid(
            "GIF",
            format!(
                "frame {i} is {:?}, frame 0 {:?}: every frame must have one size",
                frames[i].dimensions(),
                first.dimensions()
            ),
        ));
    }
    let delay = Delay::from_numer_denom_ms((1000.0 * 1000.0 / fps).round() as u32, 1000);
    crate::io::write_atomic_with(path, |w| {
        let mut enc = GifEncoder::new_with_speed(w, 10);
        enc.set_repeat(Repeat::Infinite)
            .map_err(std::io::Error::other)?;
        for f in frames {
            let rgba = RgbaImage::from_fn(f.width(), f.height(), |x, y| {
                let p = f.get_pixel(x, y).0;
                image::Rgba([p[0], p[1], p[2], 255])
            });
            enc.encode_frame(Frame::from_parts(rgba, 0, 0, delay))
                .map_err(std::io::Error::other)?;
        }
        Ok(())
    })
}

/// A camera on a horizontal circle of `radius` around `target` (at the target's height plus
/// `rise`), `angle` radians from +z towards +x, looking at `target`; `fov_y` radians.
pub fn orbit_camera(
    target: Vec3,
    radius: f32,
    rise: f32,
    angle: f32,
    fov_y: f32,
    width: u32,
    height: u32,
) -> Result<Camera> {
    if !(radius.is_finite() && radius > 0.0) {
        return Err(Error::invalid(
            "orbit camera",
            format!("a positive radius, got {radius}"),
        ));
    }
    let eye = target + Vec3::new(radius * angle.sin(), rise, radius * angle.cos());
    Camera::look_at(eye, target, Vec3::Y, fov_y, width, height)
}
