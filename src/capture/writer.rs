//! Writes views into the ActorsHQ folder layout ([`super::layout`]), the inverse of the reader:
//! floats in [0, 1] become 8-bit values `round(255·clamp(v, 0, 1))`, RGB as PNG (lossless) or
//! JPEG (quality [`JPEG_QUALITY`]), masks as 8-bit grey PNG. Every file is written atomically.

use super::calibration::Calibration;
use super::layout::{CALIBRATION_FILE, ImageKind};
use crate::io::write_atomic_with;
use crate::{Error, Result};
use image::codecs::jpeg::JpegEncoder;
use image::codecs::png::PngEncoder;
use image::{ExtendedColorType, ImageEncoder};
use ndarray::{Array2, Array3};
use std::path::{Path, PathBuf};

/// JPEG quality of written RGB images.
pub const JPEG_QUALITY: u8 = 95;

/// RGB file type of a written capture.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RgbFormat {
    Png,
    Jpeg,
}

impl RgbFormat {
    pub fn extension(self) -> &'static str {
        match self {
            RgbFormat::Png => "png",
            RgbFormat::Jpeg => "jpg",
        }
    }
}

/// A float in [0, 1] as an 8-bit value (NaN → 0).
pub fn to_u8(v: f32) -> u8 {
    if v.is_nan() {
        0
    } else {
        (v.clamp(0.0, 1.0) * 255.0).round() as u8
    }
}

fn encode(
    path: &Path,
    bytes: &[u8],
    width: u32,
    height: u32,
    color: ExtendedColorType,
    jpeg: bool,
) -> Result<()> {
    write_atomic_with(path, |w| {
        let result = if jpeg {
            JpegEncoder::new_with_quality(w, JPEG_QUALITY).write_image(bytes, width, height, color)
        } else {
            PngEncoder::new(w).write_image(bytes, width, height, color)
        };
        result.map_err(std::io::Error::other)
    })
}

/// Writes captures in the ActorsHQ layout under `root` (the folder that holds `calibration.csv`).
#[derive(Debug, Clone)]
pub struct CaptureWriter {
    root: PathBuf,
    format: RgbFormat,
}

impl CaptureWriter {
    pub fn new(root: impl AsRef<Path>, format: RgbFormat) -> Self {
        CaptureWriter {
            root: root.as_ref().to_path_buf(),
            format,
        }
    }

    pub fn root(&self) -> &Path {
        &self.root
    }

    /// Writes `calibration.csv`.
    pub fn write_calibration(&self, calibration: &Calibration) -> Result<PathBuf> {
        let path = self.root.join(CALIBRATION_FILE);
        calibration.write(&path)?;
        Ok(path)
    }

    /// Writes `camera`'s RGB image `[H, W, 3]` of `frame`; returns its path.
    pub fn write_rgb(&self, camera: &str, frame: u32, image: &Array3<f32>) -> Result<PathBuf> {
        let (h, w, c) = image.dim();
        if c != 3 || h == 0 || w == 0 {
            return Err(Error::invalid(
                "RGB image",
                format!("shape [H, W, 3] with H, W > 0, got {:?}", image.shape()),
            ));
        }
        let bytes: Vec<u8> = image.iter().map(|&v| to_u8(v)).collect();
        let path = ImageKind::Rgb.path(&self.root, camera, frame, self.format.extension());
        encode(
            &path,
            &bytes,
            w as u32,
            h as u32,
            ExtendedColorType::Rgb8,
            self.format == RgbFormat::Jpeg,
        )?;
        Ok(path)
    }

    /// Writes a foreground mask `[H, W]`; returns its path.
    pub fn write_mask(&self, camera: &str, frame: u32, mask: &Array2<f32>) -> Result<PathBuf> {
        self.write_grey(ImageKind::Mask, camera, frame, mask)
    }

    /// Writes a clothing mask `[H, W]`; returns its path.
    pub fn write_cloth_mask(
        &self,
        camera: &str,
        frame: u32,
        mask: &Array2<f32>,
    ) -> Result<PathBuf> {
        self.write_grey(ImageKind::ClothMask, camera, frame, mask)
    }

    fn write_grey(
        &self,
        kind: ImageKind,
        camera: &str,
        frame: u32,
        mask: &Array2<f32>,
    ) -> Result<PathBuf> {
        let (h, w) = mask.dim();
        if h == 0 || w == 0 {
            return Err(Error::invalid("mask", "shape [H, W] with H, W > 0"));
        }
        let bytes: Vec<u8> = mask.iter().map(|&v| to_u8(v)).collect();
        let path = kind.path(&self.root, camera, frame, "png");
        encode(
            &path,
            &bytes,
            w as u32,
            h as u32,
            ExtendedColorType::L8,
            false,
        )?;
        Ok(path)
    }
}
