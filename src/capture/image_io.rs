//! Decoding capture images to floats, and reading image sizes from headers only.
//!
//! Conventions (as ActorsHQ's and Animatable Gaussians' loaders): RGB is returned as stored
//! (8-bit sRGB values, no gamma conversion) divided by 255 (16-bit files: by 65535), so
//! `v ∈ [0, 1]`; grey images are repeated to three channels and alpha is dropped. Masks read
//! channel 0 of the stored image divided by 255 (65535), so a soft mask stays soft.

use crate::{Error, Result};
use image::{DynamicImage, ImageReader};
use ndarray::{Array2, Array3};
use std::path::Path;

/// Width and height from the file header (no pixel decode).
pub fn image_size(path: &Path) -> Result<(u32, u32)> {
    let reader = ImageReader::open(path).map_err(|e| Error::io(path, e))?;
    let reader = reader
        .with_guessed_format()
        .map_err(|e| Error::io(path, e))?;
    reader
        .into_dimensions()
        .map_err(|e| Error::format(path, "image header", format!("a PNG or JPEG image ({e})")))
}

fn decode(path: &Path) -> Result<DynamicImage> {
    let reader = ImageReader::open(path).map_err(|e| Error::io(path, e))?;
    let reader = reader
        .with_guessed_format()
        .map_err(|e| Error::io(path, e))?;
    reader
        .decode()
        .map_err(|e| Error::format(path, "image data", format!("a PNG or JPEG image ({e})")))
}

fn is_16_bit(img: &DynamicImage) -> bool {
    matches!(
        img,
        DynamicImage::ImageLuma16(_)
            | DynamicImage::ImageLumaA16(_)
            | DynamicImage::ImageRgb16(_)
            | DynamicImage::ImageRgba16(_)
    )
}

fn check_size(path: &Path, img: &DynamicImage, expected: (u32, u32)) -> Result<()> {
    if (img.width(), img.height()) != expected {
        return Err(Error::format(
            path,
            "image size",
            format!(
                "{}x{} (calibration at this scale), got {}x{}",
                expected.0,
                expected.1,
                img.width(),
                img.height()
            ),
        ));
    }
    Ok(())
}

/// Decodes an RGB image as `[H, W, 3]` floats in [0, 1]; its size must be `expected` (w, h).
pub fn read_rgb(path: &Path, expected: (u32, u32)) -> Result<Array3<f32>> {
    let img = decode(path)?;
    check_size(path, &img, expected)?;
    let (w, h) = (img.width() as usize, img.height() as usize);
    let data: Vec<f32> = if is_16_bit(&img) {
        img.to_rgb16()
            .into_raw()
            .into_iter()
            .map(|v| f32::from(v) / 65535.0)
            .collect()
    } else {
        img.to_rgb8()
            .into_raw()
            .into_iter()
            .map(|v| f32::from(v) / 255.0)
            .collect()
    };
    Ok(Array3::from_shape_vec((h, w, 3), data).expect("w·h·3 values"))
}

/// Decodes channel 0 of a mask image as `[H, W]` floats in [0, 1]; its size must be `expected`.
pub fn read_mask(path: &Path, expected: (u32, u32)) -> Result<Array2<f32>> {
    let img = decode(path)?;
    check_size(path, &img, expected)?;
    let (w, h) = (img.width() as usize, img.height() as usize);
    let channels = usize::from(img.color().channel_count());
    let raw16: Option<&[u16]> = match &img {
        DynamicImage::ImageLuma16(b) => Some(b.as_raw()),
        DynamicImage::ImageLumaA16(b) => Some(b.as_raw()),
        DynamicImage::ImageRgb16(b) => Some(b.as_raw()),
        DynamicImage::ImageRgba16(b) => Some(b.as_raw()),
        _ => None,
    };
    let data: Vec<f32> = if let Some(raw) = raw16 {
        raw.chunks_exact(channels)
            .map(|p| f32::from(p[0]) / 65535.0)
            .collect()
    } else if channels >= 1 && img.as_bytes().len() == w * h * channels {
        img.as_bytes()
            .chunks_exact(channels)
            .map(|p| f32::from(p[0]) / 255.0)
            .collect()
    } else {
        // Float or unusual layouts: convert to 8-bit RGB first, then take channel 0.
        img.to_rgb8()
            .into_raw()
            .chunks_exact(3)
            .map(|p| f32::from(p[0]) / 255.0)
            .collect()
    };
    Ok(Array2::from_shape_vec((h, w), data).expect("w·h values"))
}
