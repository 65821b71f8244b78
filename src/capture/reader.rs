//! [`Capture`]: a multi-view capture (frames × cameras) in the ActorsHQ folder layout
//! ([`super::layout`]), opened with validation and read lazily, one [`View`] at a time.
//!
//! Opening checks, from directory listings and image headers only (no pixel decode):
//! every selected camera has an image folder; every selected frame exists in every selected
//! camera; each RGB image has a mask (and a cloth mask when `cloth_masks/` exists, which must then
//! hold a folder for every camera); image sizes equal the calibration's `w // scale × h // scale`
//! (sampled or all, [`HeaderCheck`]); `smpl_params.npz`, when present, covers the frames. Each
//! failure is an error that names the file, camera and frame.

use super::Camera;
use super::calibration::Calibration;
use super::image_io::{image_size, read_mask, read_rgb};
use super::layout::{CALIBRATION_FILE, ImageKind, SMPL_PARAMS_FILE, scale_of_folder};
use super::options::{CameraId, CaptureOptions, FrameRange, HeaderCheck, SplitSpec};
use super::split::{SIGGRAPH_TEST_CAMERAS, farthest_point_views};
use crate::body::{BodySequence, load_smpl_params};
use crate::{Error, Result};
use burn::tensor::{Device, Tensor, TensorData};
use glam::DVec3;
use ndarray::{Array2, Array3};
use rayon::prelude::*;
use std::collections::{BTreeSet, HashMap, HashSet};
use std::path::{Path, PathBuf};

/// One camera of an opened capture.
#[derive(Debug, Clone, PartialEq)]
pub struct CaptureCamera {
    /// The name in `calibration.csv` (also the image folder name).
    pub name: String,
    /// 0-based row in `calibration.csv`.
    pub calibration_index: usize,
    /// The camera at the capture's scale (its `width × height` is the image size).
    pub camera: Camera,
    /// Extension of this camera's RGB files (`jpg` or `png`).
    pub rgb_extension: String,
}

impl CaptureCamera {
    /// Whether the image is taller than wide (ActorsHQ's rotated "hero" cameras).
    pub fn is_portrait(&self) -> bool {
        self.camera.height > self.camera.width
    }
}

/// Training and test cameras, as positions into [`Capture::cameras`], each sorted.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Split {
    pub train: Vec<usize>,
    pub test: Vec<usize>,
}

/// One image of the capture with its masks and camera.
#[derive(Debug, Clone)]
pub struct View {
    /// Frame number (the capture's own numbering).
    pub frame: u32,
    /// Camera name.
    pub camera_name: String,
    pub camera: Camera,
    /// RGB `[H, W, 3]`, stored values / 255 (no gamma conversion), in [0, 1].
    pub image: Array3<f32>,
    /// Foreground mask `[H, W]`: channel 0 / 255.
    pub mask: Array2<f32>,
    /// Clothing mask `[H, W]` (channel 0 / 255) when the capture has `cloth_masks/`.
    pub cloth_mask: Option<Array2<f32>>,
}

impl View {
    /// The image as a `[H, W, 3]` tensor on `device` (same values as [`View::image`]).
    pub fn image_tensor(&self, device: &Device) -> Tensor<3> {
        let (h, w, _) = self.image.dim();
        let data: Vec<f32> = self.image.iter().copied().collect();
        Tensor::from_data(TensorData::new(data, [h, w, 3]), device)
    }

    /// The foreground mask as a `[H, W]` tensor on `device`.
    pub fn mask_tensor(&self, device: &Device) -> Tensor<2> {
        mask_to_tensor(&self.mask, device)
    }

    /// The clothing mask as a `[H, W]` tensor on `device`, when the capture has cloth masks.
    pub fn cloth_mask_tensor(&self, device: &Device) -> Option<Tensor<2>> {
        self.cloth_mask.as_ref().map(|m| mask_to_tensor(m, device))
    }
}

fn mask_to_tensor(mask: &Array2<f32>, device: &Device) -> Tensor<2> {
    let (h, w) = mask.dim();
    let data: Vec<f32> = mask.iter().copied().collect();
    Tensor::from_data(TensorData::new(data, [h, w]), device)
}

/// An opened, validated capture.
#[derive(Debug, Clone)]
pub struct Capture {
    root: PathBuf,
    scale: u32,
    calibration: Calibration,
    cameras: Vec<CaptureCamera>,
    frames: Vec<u32>,
    split: Split,
    has_cloth_masks: bool,
    body: Option<BodySequence>,
}

/// File names found in one folder (empty set when the folder is missing).
fn list_dir(dir: &Path) -> Result<Option<HashSet<String>>> {
    let entries = match std::fs::read_dir(dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(Error::io(dir, e)),
    };
    let mut names = HashSet::new();
    for entry in entries {
        let entry = entry.map_err(|e| Error::io(dir, e))?;
        if let Some(name) = entry.file_name().to_str() {
            names.insert(name.to_string());
        }
    }
    Ok(Some(names))
}

/// Resolves the folder holding `calibration.csv` and the scale to read it at.
fn resolve_root(dir: &Path, scale: Option<u32>) -> Result<(PathBuf, u32)> {
    if scale == Some(0) {
        return Err(Error::invalid("capture scale", "a factor ≥ 1, got 0"));
    }
    if let Some(s) = scale {
        let sub = dir.join(format!("{s}x"));
        if sub.join(CALIBRATION_FILE).is_file() {
            return Ok((sub, s));
        }
    }
    if dir.join(CALIBRATION_FILE).is_file() {
        let s = scale.or_else(|| scale_of_folder(dir)).unwrap_or(1);
        return Ok((dir.to_path_buf(), s));
    }
    let found: Vec<String> = [1, 2, 4]
        .iter()
        .filter(|s| dir.join(format!("{s}x")).join(CALIBRATION_FILE).is_file())
        .map(|s| format!("{s}x"))
        .collect();
    let hint = if found.is_empty() {
        String::new()
    } else {
        format!(
            "; scale folders here: {} (choose one with the scale option)",
            found.join(", ")
        )
    };
    let wanted = match scale {
        Some(s) => format!("{CALIBRATION_FILE} here or in {s}x/"),
        None => format!("{CALIBRATION_FILE} here"),
    };
    Err(Error::format(
        dir.join(CALIBRATION_FILE),
        "capture folder",
        format!("{wanted} (ActorsHQ layout){hint}"),
    ))
}

/// Positions into `calibration` of the selected cameras, in the order asked for.
fn select_cameras(
    calibration: &Calibration,
    path: &Path,
    wanted: Option<&[CameraId]>,
) -> Result<Vec<usize>> {
    let Some(wanted) = wanted else {
        return Ok((0..calibration.len()).collect());
    };
    if wanted.is_empty() {
        return Err(Error::invalid("camera selection", "at least one camera"));
    }
    let mut out = Vec::with_capacity(wanted.len());
    for id in wanted {
        let i = resolve_camera(calibration, path, id)?;
        if out.contains(&i) {
            return Err(Error::invalid(
                "camera selection",
                format!("camera {id} is listed twice"),
            ));
        }
        out.push(i);
    }
    Ok(out)
}

/// Every camera folder under `rgbs/` must have a calibration row: a folder without one is a
/// calibration that disagrees with the images (a row lost in an edit, the wrong
/// calibration.csv), which would otherwise be ignored silently.
fn check_no_orphan_cameras(
    root: &Path,
    calibration: &Calibration,
    calib_path: &Path,
) -> Result<()> {
    let rgbs = root.join(ImageKind::Rgb.dir());
    let Some(names) = list_dir(&rgbs)? else {
        return Ok(());
    };
    let mut orphans: Vec<&String> = names
        .iter()
        .filter(|n| rgbs.join(n).is_dir() && calibration.row(n).is_none())
        .collect();
    orphans.sort();
    if let Some(first) = orphans.first() {
        let list: Vec<&str> = orphans.iter().map(|s| s.as_str()).collect();
        return Err(Error::format(
            calib_path,
            format!("camera {first}"),
            format!(
                "a row for every camera folder in {}/ (no row for {})",
                ImageKind::Rgb.dir(),
                list.join(", ")
            ),
        ));
    }
    Ok(())
}

fn resolve_camera(calibration: &Calibration, path: &Path, id: &CameraId) -> Result<usize> {
    match id {
        CameraId::Index(i) if *i < calibration.len() => Ok(*i),
        CameraId::Index(i) => Err(Error::format(
            path,
            format!("camera index {i}"),
            format!(
                "an index below the {} cameras of the file",
                calibration.len()
            ),
        )),
        CameraId::Name(n) => calibration.names().position(|m| m == n).ok_or_else(|| {
            Error::format(
                path,
                format!("camera {n}"),
                "a camera name in the name column",
            )
        }),
    }
}

/// The frames of one camera's RGB folder and their (single) extension.
fn rgb_frames(root: &Path, camera: &str) -> Result<(BTreeSet<u32>, String)> {
    let dir = ImageKind::Rgb.camera_dir(root, camera);
    let names = list_dir(&dir)?.ok_or_else(|| {
        Error::format(
            &dir,
            format!("camera {camera}"),
            format!(
                "an image folder for every camera of {CALIBRATION_FILE} (rgbs/{camera}/{camera}_rgb000000.jpg)"
            ),
        )
    })?;
    let mut frames = BTreeSet::new();
    let mut exts = BTreeSet::new();
    for name in &names {
        if let Some((f, ext)) = ImageKind::Rgb.parse_file_name(camera, name) {
            if !frames.insert(f) {
                return Err(Error::format(
                    dir.join(name),
                    format!("camera {camera} frame {f}"),
                    "one RGB file per frame (found both .jpg and .png)",
                ));
            }
            exts.insert(ext.to_string());
        }
    }
    if frames.is_empty() {
        return Err(Error::format(
            &dir,
            format!("camera {camera}"),
            format!(
                "images named {}",
                ImageKind::Rgb.file_name(camera, 0, "jpg")
            ),
        ));
    }
    if exts.len() > 1 {
        return Err(Error::format(
            &dir,
            format!("camera {camera}"),
            "one RGB file type per camera, found both .jpg and .png",
        ));
    }
    let ext = exts.into_iter().next().expect("non-empty");
    Ok((frames, ext))
}

/// Checks that every `frames` file of `kind` exists for `camera`.
fn check_files(root: &Path, kind: ImageKind, camera: &str, frames: &[u32]) -> Result<()> {
    let dir = kind.camera_dir(root, camera);
    let names = list_dir(&dir)?.ok_or_else(|| {
        Error::format(
            &dir,
            format!("camera {camera}"),
            format!("a {} folder for the camera", kind.dir()),
        )
    })?;
    for &f in frames {
        let name = kind.file_name(camera, f, "png");
        if !names.contains(&name) {
            let what = match kind {
                ImageKind::Mask => "a mask for every RGB image",
                ImageKind::ClothMask => "a cloth mask for every RGB image",
                ImageKind::Rgb => "an RGB image for every frame",
            };
            return Err(Error::format(
                dir.join(name),
                format!("camera {camera} frame {f}"),
                what,
            ));
        }
    }
    Ok(())
}

impl Capture {
    /// Opens the capture in `dir` (a folder holding `calibration.csv`, or an ActorsHQ sequence
    /// folder holding `1x/ 2x/ 4x/` with `options.scale` choosing one) and validates it.
    pub fn open(dir: impl AsRef<Path>, options: &CaptureOptions) -> Result<Self> {
        let dir = dir.as_ref();
        let (root, scale) = resolve_root(dir, options.scale)?;
        let calib_path = root.join(CALIBRATION_FILE);
        let calibration = Calibration::read(&calib_path)?;
        let positions = select_cameras(&calibration, &calib_path, options.cameras.as_deref())?;
        let rows = calibration.rows();
        check_no_orphan_cameras(&root, &calibration, &calib_path)?;

        // Cameras and their frames (directory listings, in parallel over cameras).
        let listed: Vec<(BTreeSet<u32>, String)> = positions
            .par_iter()
            .map(|&i| rgb_frames(&root, &rows[i].name))
            .collect::<Result<_>>()?;
        let mut cameras = Vec::with_capacity(positions.len());
        for (&i, (_, ext)) in positions.iter().zip(&listed) {
            let camera = rows[i].camera_scaled(scale).map_err(|e| {
                Error::format(
                    &calib_path,
                    format!("camera {}", rows[i].name),
                    e.to_string(),
                )
            })?;
            cameras.push(CaptureCamera {
                name: rows[i].name.clone(),
                calibration_index: i,
                camera,
                rgb_extension: ext.clone(),
            });
        }

        let frames = select_frames(&root, &cameras, &listed, options.frames)?;

        // Masks and cloth masks for every selected view.
        let cloth_dir = root.join(ImageKind::ClothMask.dir());
        let has_cloth_masks = cloth_dir.is_dir();
        if has_cloth_masks {
            let missing: Vec<&str> = cameras
                .iter()
                .filter(|c| !ImageKind::ClothMask.camera_dir(&root, &c.name).is_dir())
                .map(|c| c.name.as_str())
                .collect();
            if !missing.is_empty() {
                return Err(Error::format(
                    ImageKind::ClothMask.camera_dir(&root, missing[0]),
                    format!("camera {}", missing[0]),
                    format!(
                        "cloth masks for every camera once {}/ exists (missing for {})",
                        ImageKind::ClothMask.dir(),
                        missing.join(", ")
                    ),
                ));
            }
        }
        cameras.par_iter().try_for_each(|c| {
            check_files(&root, ImageKind::Mask, &c.name, &frames)?;
            if has_cloth_masks {
                check_files(&root, ImageKind::ClothMask, &c.name, &frames)?;
            }
            Ok::<_, Error>(())
        })?;

        let split = make_split(
            &calibration,
            &calib_path,
            &positions,
            &cameras,
            &options.split,
        )?;

        let mut capture = Capture {
            root,
            scale,
            calibration,
            cameras,
            frames,
            split,
            has_cloth_masks,
            body: None,
        };
        capture.check_headers(options.header_check)?;
        capture.body = capture.load_body()?;
        Ok(capture)
    }

    /// Image sizes from headers against the calibration at this scale.
    fn check_headers(&self, level: HeaderCheck) -> Result<()> {
        let frames: Vec<u32> = match level {
            HeaderCheck::All => self.frames.clone(),
            HeaderCheck::Sample => {
                let mut f = vec![self.frames[0]];
                if self.frames.len() > 1 {
                    f.push(*self.frames.last().expect("non-empty"));
                }
                f
            }
        };
        let jobs: Vec<(usize, u32)> = (0..self.cameras.len())
            .flat_map(|c| frames.iter().map(move |&f| (c, f)))
            .collect();
        jobs.par_iter().try_for_each(|&(c, f)| {
            let cam = &self.cameras[c];
            let expected = (cam.camera.width, cam.camera.height);
            let mut paths = vec![self.rgb_path(c, f), self.mask_path(c, f)];
            if self.has_cloth_masks {
                paths.push(self.cloth_mask_path(c, f));
            }
            for p in paths {
                let got = image_size(&p)?;
                if got != expected {
                    return Err(Error::format(
                        &p,
                        format!("camera {} frame {f} image size", cam.name),
                        format!(
                            "{}x{} ({}x{} in {CALIBRATION_FILE} at scale {}), got {}x{}",
                            expected.0,
                            expected.1,
                            self.calibration.rows()[cam.calibration_index].width,
                            self.calibration.rows()[cam.calibration_index].height,
                            self.scale,
                            got.0,
                            got.1
                        ),
                    ));
                }
            }
            Ok(())
        })
    }

    /// `smpl_params.npz` in the root or, for a scale folder, its parent.
    fn load_body(&self) -> Result<Option<BodySequence>> {
        let mut candidates = vec![self.root.join(SMPL_PARAMS_FILE)];
        if scale_of_folder(&self.root).is_some()
            && let Some(parent) = self.root.parent()
        {
            candidates.push(parent.join(SMPL_PARAMS_FILE));
        }
        let Some(path) = candidates.into_iter().find(|p| p.is_file()) else {
            return Ok(None);
        };
        let body = load_smpl_params(&path)?;
        let last = *self.frames.last().expect("non-empty");
        if (last as usize) >= body.frame_count() {
            return Err(Error::format(
                &path,
                "global_orient",
                format!(
                    "one row per capture frame up to frame {last} (rows are frame numbers), got {} rows",
                    body.frame_count()
                ),
            ));
        }
        Ok(Some(body))
    }

    /// The folder holding `calibration.csv`, `rgbs/`, `masks/`.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// The image downscale factor (1, 2, 4, …).
    pub fn scale(&self) -> u32 {
        self.scale
    }

    /// The whole calibration file (all cameras, also those not selected).
    pub fn calibration(&self) -> &Calibration {
        &self.calibration
    }

    /// Selected cameras, in selection order.
    pub fn cameras(&self) -> &[CaptureCamera] {
        &self.cameras
    }

    /// Position of the camera named `name` in [`Capture::cameras`].
    pub fn camera_position(&self, name: &str) -> Option<usize> {
        self.cameras.iter().position(|c| c.name == name)
    }

    /// Selected frame numbers, ascending.
    pub fn frames(&self) -> &[u32] {
        &self.frames
    }

    /// The train/test split of the selected cameras.
    pub fn split(&self) -> &Split {
        &self.split
    }

    pub fn has_cloth_masks(&self) -> bool {
        self.has_cloth_masks
    }

    /// Body parameters from `smpl_params.npz` (row = frame number), when the capture has them.
    pub fn body(&self) -> Option<&BodySequence> {
        self.body.as_ref()
    }

    /// World-space centres of the selected cameras, by camera position (what the even split
    /// samples).
    pub fn camera_centers(&self) -> Vec<DVec3> {
        camera_centers(&self.calibration, &self.cameras)
    }

    /// Number of views: frames × cameras.
    pub fn view_count(&self) -> usize {
        self.frames.len() * self.cameras.len()
    }

    /// Path of camera position `camera`'s RGB image of frame number `frame`.
    pub fn rgb_path(&self, camera: usize, frame: u32) -> PathBuf {
        let c = &self.cameras[camera];
        ImageKind::Rgb.path(&self.root, &c.name, frame, &c.rgb_extension)
    }

    /// Path of the foreground mask.
    pub fn mask_path(&self, camera: usize, frame: u32) -> PathBuf {
        ImageKind::Mask.path(&self.root, &self.cameras[camera].name, frame, "png")
    }

    /// Path of the clothing mask (whether or not the capture has them).
    pub fn cloth_mask_path(&self, camera: usize, frame: u32) -> PathBuf {
        ImageKind::ClothMask.path(&self.root, &self.cameras[camera].name, frame, "png")
    }

    /// Reads the view of frame position `frame` (into [`Capture::frames`]) and camera position
    /// `camera` (into [`Capture::cameras`]); decodes the images now.
    pub fn view(&self, frame: usize, camera: usize) -> Result<View> {
        let f = *self.frames.get(frame).ok_or_else(|| {
            Error::invalid(
                "frame position",
                format!("below {}, got {frame}", self.frames.len()),
            )
        })?;
        let c = self.cameras.get(camera).ok_or_else(|| {
            Error::invalid(
                "camera position",
                format!("below {}, got {camera}", self.cameras.len()),
            )
        })?;
        let size = (c.camera.width, c.camera.height);
        let image = read_rgb(&self.rgb_path(camera, f), size)?;
        let mask = read_mask(&self.mask_path(camera, f), size)?;
        let cloth_mask = if self.has_cloth_masks {
            Some(read_mask(&self.cloth_mask_path(camera, f), size)?)
        } else {
            None
        };
        Ok(View {
            frame: f,
            camera_name: c.name.clone(),
            camera: c.camera,
            image,
            mask,
            cloth_mask,
        })
    }

    /// Fully decodes the images of `views` ((frame position, camera position) pairs) and drops
    /// the pixels: a truncated or corrupt file that passes the header check fails here, before
    /// any long work starts, naming the file. Views are decoded in parallel; `on_view` is called
    /// after each.
    pub fn decode_views(&self, views: &[(usize, usize)], on_view: impl Fn() + Sync) -> Result<()> {
        views.par_iter().try_for_each(|&(f, c)| {
            self.view(f, c)?;
            on_view();
            Ok(())
        })
    }

    /// Every (frame position, camera position) pair of the cameras at `cameras` positions.
    pub fn views_of(&self, cameras: &[usize]) -> Vec<(usize, usize)> {
        (0..self.frames.len())
            .flat_map(|f| cameras.iter().map(move |&c| (f, c)))
            .collect()
    }

    /// Reads the view of frame number `frame` seen by the camera named `camera`.
    pub fn view_named(&self, frame: u32, camera: &str) -> Result<View> {
        let fi = self.frames.binary_search(&frame).map_err(|_| {
            Error::invalid(
                "frame",
                format!("frame {frame} is not among the selected frames"),
            )
        })?;
        let ci = self.camera_position(camera).ok_or_else(|| {
            Error::invalid(
                "camera",
                format!("{camera} is not among the selected cameras"),
            )
        })?;
        self.view(fi, ci)
    }
}

/// The selected frame numbers: the union over cameras within `range`; each must exist in every
/// camera.
fn select_frames(
    root: &Path,
    cameras: &[CaptureCamera],
    listed: &[(BTreeSet<u32>, String)],
    range: FrameRange,
) -> Result<Vec<u32>> {
    let all: BTreeSet<u32> = listed.iter().flat_map(|(f, _)| f.iter().copied()).collect();
    let (first, last) = (
        *all.first().expect("non-empty"),
        *all.last().expect("non-empty"),
    );
    if let Some(end) = range.end
        && end > last.saturating_add(1)
    {
        return Err(Error::format(
            root.join(ImageKind::Rgb.dir()),
            "frame range",
            format!(
                "an end ≤ {} (frames {first}..={last} on disk), got {}:{end}",
                last.saturating_add(1),
                range.start
            ),
        ));
    }
    let frames: Vec<u32> = all.into_iter().filter(|&f| range.contains(f)).collect();
    if frames.is_empty() {
        return Err(Error::format(
            root.join(ImageKind::Rgb.dir()),
            "frame range",
            format!(
                "at least one frame in {}:{}:{} (frames {first}..={last} on disk)",
                range.start,
                range.end.map(|e| e.to_string()).unwrap_or_default(),
                range.step()
            ),
        ));
    }
    for (cam, (have, ext)) in cameras.iter().zip(listed) {
        if let Some(&f) = frames.iter().find(|f| !have.contains(f)) {
            return Err(Error::format(
                ImageKind::Rgb.path(root, &cam.name, f, ext),
                format!("camera {} frame {f}", cam.name),
                "an RGB image for every frame that other cameras have",
            ));
        }
    }
    Ok(frames)
}

/// Builds the split of the selected cameras.
/// World-space centres of `cameras` (positions as in the slice), from their calibration rows.
fn camera_centers(calibration: &Calibration, cameras: &[CaptureCamera]) -> Vec<DVec3> {
    cameras
        .iter()
        .map(|c| calibration.rows()[c.calibration_index].center)
        .collect()
}

fn make_split(
    calibration: &Calibration,
    calib_path: &Path,
    positions: &[usize],
    cameras: &[CaptureCamera],
    spec: &SplitSpec,
) -> Result<Split> {
    let n = cameras.len();
    let from_train = |train: Vec<usize>| {
        let test = (0..n).filter(|i| !train.contains(i)).collect();
        Split { train, test }
    };
    let from_test = |test: Vec<usize>| {
        let train = (0..n).filter(|i| !test.contains(i)).collect();
        Split { train, test }
    };
    // Positions in `cameras` of calibration rows; a row that is not selected is an error.
    let to_positions = |rows: Vec<usize>, what: &str| -> Result<Vec<usize>> {
        let index: HashMap<usize, usize> =
            positions.iter().enumerate().map(|(p, &r)| (r, p)).collect();
        let mut out = Vec::with_capacity(rows.len());
        for r in rows {
            let p = *index.get(&r).ok_or_else(|| {
                Error::invalid(
                    what,
                    format!(
                        "camera {} is not among the selected cameras",
                        calibration.rows()[r].name
                    ),
                )
            })?;
            if !out.contains(&p) {
                out.push(p);
            }
        }
        out.sort_unstable();
        Ok(out)
    };
    let resolve_all = |ids: &[CameraId]| -> Result<Vec<usize>> {
        ids.iter()
            .map(|id| resolve_camera(calibration, calib_path, id))
            .collect()
    };
    Ok(match spec {
        SplitSpec::AllTrain => from_train((0..n).collect()),
        SplitSpec::EvenTrain(count) => {
            if *count == 0 || *count > n {
                return Err(Error::invalid(
                    "training camera count",
                    format!("between 1 and the {n} selected cameras, got {count}"),
                ));
            }
            from_train(farthest_point_views(
                &camera_centers(calibration, cameras),
                *count,
            ))
        }
        SplitSpec::TrainCameras(ids) => {
            from_train(to_positions(resolve_all(ids)?, "training cameras")?)
        }
        SplitSpec::TestCameras(ids) => from_test(to_positions(resolve_all(ids)?, "test cameras")?),
        SplitSpec::SiggraphTest => {
            let need = SIGGRAPH_TEST_CAMERAS.iter().max().expect("non-empty") + 1;
            if calibration.len() < need {
                return Err(Error::format(
                    calib_path,
                    "cameras",
                    format!(
                        "the ActorsHQ rig ({need}+ cameras) for the siggraph_test split, got {}",
                        calibration.len()
                    ),
                ));
            }
            from_test(to_positions(
                SIGGRAPH_TEST_CAMERAS.to_vec(),
                "siggraph_test cameras",
            )?)
        }
    })
}
