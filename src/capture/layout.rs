//! File-name patterns of an ActorsHQ-layout capture folder (research note
//! `anchor-avatars-formats.md` §1a), relative to the scale folder (`1x/`, `2x/`, `4x/`) or to a
//! synthetic capture's root:
//!
//! ```text
//! calibration.csv
//! rgbs/{cam}/{cam}_rgb{frame:06}.jpg            (or .png)
//! masks/{cam}/{cam}_mask{frame:06}.png
//! cloth_masks/{cam}/{cam}_clothmask{frame:06}.png   (optional; pica's own pattern, mirrors masks)
//! smpl_params.npz                                (optional; here or in the parent of a scale folder)
//! ```
//!
//! Frame numbers are the capture's own (0-based in ActorsHQ) and written with six digits.

use std::path::{Path, PathBuf};

/// `calibration.csv`.
pub const CALIBRATION_FILE: &str = "calibration.csv";
/// Animatable Gaussians' per-sequence SMPL-X fits.
pub const SMPL_PARAMS_FILE: &str = "smpl_params.npz";
/// Folder of RGB images (background removed).
pub const RGB_DIR: &str = "rgbs";
/// Folder of foreground masks.
pub const MASK_DIR: &str = "masks";
/// Folder of clothing-segmentation masks.
pub const CLOTH_MASK_DIR: &str = "cloth_masks";

/// The three per-view image kinds and their file-name infixes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ImageKind {
    /// `rgbs/{cam}/{cam}_rgb{frame:06}.{jpg,png}`.
    Rgb,
    /// `masks/{cam}/{cam}_mask{frame:06}.png`.
    Mask,
    /// `cloth_masks/{cam}/{cam}_clothmask{frame:06}.png`.
    ClothMask,
}

impl ImageKind {
    /// The top-level folder holding one sub-folder per camera.
    pub fn dir(self) -> &'static str {
        match self {
            ImageKind::Rgb => RGB_DIR,
            ImageKind::Mask => MASK_DIR,
            ImageKind::ClothMask => CLOTH_MASK_DIR,
        }
    }

    /// The word between `{cam}_` and the frame number.
    pub fn infix(self) -> &'static str {
        match self {
            ImageKind::Rgb => "rgb",
            ImageKind::Mask => "mask",
            ImageKind::ClothMask => "clothmask",
        }
    }

    /// The file-name extensions this kind may use. RGB images are JPEG in ActorsHQ and PNG in
    /// lossless synthetic captures; masks are always PNG.
    pub fn extensions(self) -> &'static [&'static str] {
        match self {
            ImageKind::Rgb => &["jpg", "png"],
            ImageKind::Mask | ImageKind::ClothMask => &["png"],
        }
    }

    /// `root/{dir}/{cam}`.
    pub fn camera_dir(self, root: &Path, camera: &str) -> PathBuf {
        root.join(self.dir()).join(camera)
    }

    /// The file name of `camera`'s image of `frame` with extension `ext`.
    pub fn file_name(self, camera: &str, frame: u32, ext: &str) -> String {
        format!("{camera}_{}{frame:06}.{ext}", self.infix())
    }

    /// `root/{dir}/{cam}/{cam}_{infix}{frame:06}.{ext}`.
    pub fn path(self, root: &Path, camera: &str, frame: u32, ext: &str) -> PathBuf {
        self.camera_dir(root, camera)
            .join(self.file_name(camera, frame, ext))
    }

    /// Parses a file name of this kind for `camera`: the frame number and the extension, or
    /// `None` when the name does not follow the pattern (other files are ignored).
    pub fn parse_file_name<'a>(self, camera: &str, name: &'a str) -> Option<(u32, &'a str)> {
        let rest = name.strip_prefix(camera)?.strip_prefix('_')?;
        let rest = rest.strip_prefix(self.infix())?;
        let (digits, ext) = rest.split_once('.')?;
        if digits.len() < 6 || !digits.bytes().all(|b| b.is_ascii_digit()) {
            return None;
        }
        let ext = self
            .extensions()
            .iter()
            .find(|e| e.eq_ignore_ascii_case(ext))
            .map(|_| ext)?;
        Some((digits.parse().ok()?, ext))
    }
}

/// The scale of a folder named `1x`, `2x`, `4x`, … (`None` for any other name).
pub fn scale_of_folder(dir: &Path) -> Option<u32> {
    let name = dir.file_name()?.to_str()?;
    let n: u32 = name.strip_suffix('x')?.parse().ok()?;
    (n >= 1).then_some(n)
}
