//! 8-bit PNG output of linear `[0, 1]` float images (stored as-is, as the datasets do).

use crate::{Error, Result};
use std::path::Path;

/// Quantises a `[0, 1]` value to 8 bits: `round(255·clamp(v, 0, 1))`; NaN becomes 0.
pub fn to_u8(v: f32) -> u8 {
    if v.is_nan() {
        0
    } else {
        (v.clamp(0.0, 1.0) * 255.0).round() as u8
    }
}

/// Writes an RGB image (`pixels` = `[height, width, 3]` row-major) as an 8-bit PNG, atomically.
pub fn write_png_rgb(
    path: impl AsRef<Path>,
    width: u32,
    height: u32,
    pixels: &[f32],
) -> Result<()> {
    let path = path.as_ref();
    let want = width as usize * height as usize * 3;
    if pixels.len() != want {
        return Err(Error::invalid(
            "image pixels",
            format!(
                "{want} values for {width}x{height} RGB, got {}",
                pixels.len()
            ),
        ));
    }
    let bytes: Vec<u8> = pixels.iter().map(|&v| to_u8(v)).collect();
    let img = image::RgbImage::from_raw(width, height, bytes)
        .ok_or_else(|| Error::invalid("image pixels", "a buffer matching the image size"))?;
    let mut encoded = Vec::new();
    img.write_to(
        &mut std::io::Cursor::new(&mut encoded),
        image::ImageFormat::Png,
    )
    .map_err(|e| Error::invalid("PNG encoding", e.to_string()))?;
    crate::io::write_atomic(path, &encoded)
}
