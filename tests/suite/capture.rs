//! The ActorsHQ-layout capture reader: small fake captures written into temp folders (PNG/JPEG
//! images made with the `image` crate, `calibration.csv` written by `Calibration::write`).

use glam::{DVec3, Vec3};
use image::{GrayImage, Luma, Rgb, RgbImage};
use ndarray::{Array1, Array2};
use pica::capture::split::{SIGGRAPH_TEST_CAMERAS, min_pairwise_angle};
use pica::capture::{
    Calibration, Camera, CameraId, Capture, CaptureOptions, FrameRange, HeaderCheck, SplitSpec,
};
use std::path::{Path, PathBuf};

/// A temp folder removed on drop.
struct TempDir(PathBuf);

impl TempDir {
    fn new(name: &str) -> Self {
        let dir = std::env::temp_dir().join(format!("pica-capture-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        TempDir(dir)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// One fake camera: name, full-size image (w, h), position on the rig.
struct FakeCam {
    name: String,
    width: u32,
    height: u32,
    eye: Vec3,
}

/// A fake capture: cameras, frame numbers, RGB extension, cloth masks, downscale of the images.
struct Fake {
    cams: Vec<FakeCam>,
    frames: Vec<u32>,
    ext: &'static str,
    cloth: bool,
    scale: u32,
}

fn ring(n: usize, width: u32, height: u32) -> Vec<FakeCam> {
    (0..n)
        .map(|i| {
            let a = i as f32 / n as f32 * std::f32::consts::TAU;
            FakeCam {
                name: format!("Cam{:03}", i + 1),
                width,
                height,
                eye: Vec3::new(3.0 * a.cos(), 1.0, 3.0 * a.sin()),
            }
        })
        .collect()
}

/// Three cameras: two landscape 12×8, one portrait 8×12.
fn three_cams() -> Vec<FakeCam> {
    let mut cams = ring(3, 12, 8);
    cams[2].width = 8;
    cams[2].height = 12;
    cams
}

fn rgb_value(cam: usize, frame: u32, x: u32, y: u32) -> [u8; 3] {
    let v = |k: u32| ((x * 37 + y * 11 + cam as u32 * 50 + frame * 20 + k * 85) % 256) as u8;
    [v(0), v(1), v(2)]
}

fn mask_value(cam: usize, frame: u32, x: u32, y: u32) -> u8 {
    ((x * 7 + y * 13 + cam as u32 * 3 + frame) % 256) as u8
}

fn cloth_value(cam: usize, frame: u32, x: u32, y: u32) -> u8 {
    if (x + y + cam as u32 + frame).is_multiple_of(2) {
        255
    } else {
        0
    }
}

/// Smooth image for JPEG (little compression error).
fn smooth_value(x: u32, y: u32, w: u32, h: u32) -> [u8; 3] {
    [(x * 255 / w.max(1)) as u8, (y * 255 / h.max(1)) as u8, 128]
}

impl Fake {
    fn new(cams: Vec<FakeCam>) -> Self {
        Fake {
            cams,
            frames: vec![0, 1, 2],
            ext: "png",
            cloth: true,
            scale: 1,
        }
    }

    fn calibration(&self) -> Calibration {
        let cams: Vec<(String, Camera)> = self
            .cams
            .iter()
            .map(|c| {
                let cam =
                    Camera::look_at(c.eye, Vec3::ZERO, Vec3::Y, 0.8, c.width, c.height).unwrap();
                (c.name.clone(), cam)
            })
            .collect();
        Calibration::from_cameras(cams.iter().map(|(n, c)| (n.as_str(), c))).unwrap()
    }

    /// Writes the capture into `root` (the folder holding calibration.csv).
    fn write(&self, root: &Path) {
        std::fs::create_dir_all(root).unwrap();
        self.calibration()
            .write(root.join("calibration.csv"))
            .unwrap();
        for (ci, c) in self.cams.iter().enumerate() {
            let (w, h) = (c.width / self.scale, c.height / self.scale);
            for sub in ["rgbs", "masks"] {
                std::fs::create_dir_all(root.join(sub).join(&c.name)).unwrap();
            }
            if self.cloth {
                std::fs::create_dir_all(root.join("cloth_masks").join(&c.name)).unwrap();
            }
            for &f in &self.frames {
                let rgb = RgbImage::from_fn(w, h, |x, y| {
                    if self.ext == "jpg" {
                        Rgb(smooth_value(x, y, w, h))
                    } else {
                        Rgb(rgb_value(ci, f, x, y))
                    }
                });
                rgb.save(rgb_path(root, &c.name, f, self.ext)).unwrap();
                GrayImage::from_fn(w, h, |x, y| Luma([mask_value(ci, f, x, y)]))
                    .save(mask_path(root, &c.name, f))
                    .unwrap();
                if self.cloth {
                    GrayImage::from_fn(w, h, |x, y| Luma([cloth_value(ci, f, x, y)]))
                        .save(cloth_path(root, &c.name, f))
                        .unwrap();
                }
            }
        }
    }
}

fn rgb_path(root: &Path, cam: &str, f: u32, ext: &str) -> PathBuf {
    root.join(format!("rgbs/{cam}/{cam}_rgb{f:06}.{ext}"))
}
fn mask_path(root: &Path, cam: &str, f: u32) -> PathBuf {
    root.join(format!("masks/{cam}/{cam}_mask{f:06}.png"))
}
fn cloth_path(root: &Path, cam: &str, f: u32) -> PathBuf {
    root.join(format!("cloth_masks/{cam}/{cam}_clothmask{f:06}.png"))
}

fn open(dir: &Path) -> pica::Result<Capture> {
    Capture::open(dir, &CaptureOptions::default())
}

/// The error message of a failed open, which must name `file`.
fn open_err(dir: &Path, options: &CaptureOptions, file: &Path) -> String {
    let err = Capture::open(dir, options)
        .expect_err("a broken capture must be rejected")
        .to_string();
    assert!(
        err.contains(&file.display().to_string()),
        "error should name {}: {err}",
        file.display()
    );
    err
}

#[test]
fn png_views_round_trip_pixels_masks_and_cameras() {
    let tmp = TempDir::new("png");
    let fake = Fake::new(three_cams());
    fake.write(&tmp.0);
    let cap = open(&tmp.0).unwrap();
    assert_eq!(cap.frames(), &[0, 1, 2]);
    assert_eq!(cap.scale(), 1);
    assert!(cap.has_cloth_masks());
    assert!(cap.body().is_none());
    let names: Vec<&str> = cap.cameras().iter().map(|c| c.name.as_str()).collect();
    assert_eq!(names, ["Cam001", "Cam002", "Cam003"]);
    assert_eq!(cap.view_count(), 9);
    assert!(!cap.cameras()[0].is_portrait());
    assert!(cap.cameras()[2].is_portrait());
    let calib = fake.calibration();
    for (ci, c) in fake.cams.iter().enumerate() {
        let expected_cam = calib.camera(&c.name, 1).unwrap();
        for (fi, &f) in fake.frames.iter().enumerate() {
            let v = cap.view(fi, ci).unwrap();
            assert_eq!((v.frame, v.camera_name.as_str()), (f, c.name.as_str()));
            assert_eq!(v.camera, expected_cam);
            let (h, w) = (c.height as usize, c.width as usize);
            assert_eq!(v.image.shape(), &[h, w, 3]);
            assert_eq!(v.mask.shape(), &[h, w]);
            let cloth = v.cloth_mask.as_ref().unwrap();
            for y in 0..h {
                for x in 0..w {
                    let (xu, yu) = (x as u32, y as u32);
                    let rgb = rgb_value(ci, f, xu, yu);
                    for (k, &c) in rgb.iter().enumerate() {
                        assert_eq!(v.image[[y, x, k]], f32::from(c) / 255.0);
                    }
                    assert_eq!(v.mask[[y, x]], f32::from(mask_value(ci, f, xu, yu)) / 255.0);
                    assert_eq!(cloth[[y, x]], f32::from(cloth_value(ci, f, xu, yu)) / 255.0);
                }
            }
        }
    }
    // Tensors carry the same values as the arrays.
    #[allow(deprecated)]
    let device = burn::tensor::Device::ndarray();
    let v = cap.view(1, 2).unwrap();
    let t = v.image_tensor(&device);
    assert_eq!(t.dims(), [12, 8, 3]);
    let flat: Vec<f32> = t.into_data().try_to_vec::<f32>().unwrap();
    assert_eq!(flat, v.image.iter().copied().collect::<Vec<_>>());
    let m: Vec<f32> = v
        .mask_tensor(&device)
        .into_data()
        .try_to_vec::<f32>()
        .unwrap();
    assert_eq!(m, v.mask.iter().copied().collect::<Vec<_>>());
    assert_eq!(v.cloth_mask_tensor(&device).unwrap().dims(), [12, 8]);

    let v = cap.view_named(2, "Cam002").unwrap();
    assert_eq!((v.frame, v.camera_name.as_str()), (2, "Cam002"));
    assert!(cap.view(3, 0).is_err());
    assert!(cap.view(0, 3).is_err());
    assert!(cap.view_named(7, "Cam001").is_err());
}

#[test]
fn mask_reads_channel_zero_of_an_rgb_png() {
    let tmp = TempDir::new("maskrgb");
    let mut fake = Fake::new(ring(1, 6, 4));
    fake.frames = vec![0];
    fake.cloth = false;
    fake.write(&tmp.0);
    // Overwrite the mask with an RGB PNG whose channels differ: channel 0 must be used.
    RgbImage::from_fn(6, 4, |x, y| Rgb([(x * 40) as u8, 255, (y * 60) as u8]))
        .save(mask_path(&tmp.0, "Cam001", 0))
        .unwrap();
    let cap = open(&tmp.0).unwrap();
    assert!(!cap.has_cloth_masks());
    let v = cap.view(0, 0).unwrap();
    assert!(v.cloth_mask.is_none());
    for y in 0..4 {
        for x in 0..6 {
            assert_eq!(v.mask[[y, x]], (x * 40) as f32 / 255.0);
        }
    }
}

#[test]
fn jpeg_views_decode_close_to_what_was_written() {
    let tmp = TempDir::new("jpg");
    let mut fake = Fake::new(ring(2, 32, 24));
    fake.ext = "jpg";
    fake.cloth = false;
    fake.write(&tmp.0);
    let cap = open(&tmp.0).unwrap();
    assert_eq!(cap.cameras()[0].rgb_extension, "jpg");
    let v = cap.view(1, 1).unwrap();
    let mut err = 0.0;
    for y in 0..24 {
        for x in 0..32 {
            let want = smooth_value(x, y, 32, 24);
            for (k, &c) in want.iter().enumerate() {
                err += (v.image[[y as usize, x as usize, k]] - f32::from(c) / 255.0).abs();
            }
        }
    }
    let mean = err / (32.0 * 24.0 * 3.0);
    assert!(mean < 0.02, "mean JPEG error {mean}");
    assert!(v.image.iter().all(|&p| (0.0..=1.0).contains(&p)));
}

/// An ActorsHQ sequence folder with a `2x/` scale folder (full-size calibration, halved images)
/// and `smpl_params.npz` beside the scale folders.
fn write_actorshq_2x(seq: &Path, smpl_rows: usize) -> Fake {
    let mut fake = Fake::new(three_cams());
    fake.scale = 2;
    fake.cloth = false;
    fake.write(&seq.join("2x"));
    let mut npz = pica::io::npz::NpzOut::create(seq.join("smpl_params.npz")).unwrap();
    let n = smpl_rows;
    npz.add("betas", &Array2::<f32>::zeros((1, 10))).unwrap();
    npz.add("global_orient", &Array2::<f32>::zeros((n, 3)))
        .unwrap();
    let transl = Array2::from_shape_fn((n, 3), |(i, k)| (i * 3 + k) as f32 * 0.01);
    npz.add("transl", &transl).unwrap();
    npz.add("body_pose", &Array2::<f32>::zeros((n, 63)))
        .unwrap();
    npz.add("unused", &Array1::<f32>::zeros(2)).unwrap();
    npz.finish().unwrap();
    fake
}

#[test]
fn scale_folder_halves_image_sizes_and_finds_smpl_params() {
    let tmp = TempDir::new("scale");
    let seq = tmp.0.join("Actor01").join("Sequence1");
    let fake = write_actorshq_2x(&seq, 3);
    let opts = CaptureOptions {
        scale: Some(2),
        header_check: HeaderCheck::All,
        ..Default::default()
    };
    let cap = Capture::open(&seq, &opts).unwrap();
    assert_eq!(cap.scale(), 2);
    assert_eq!(cap.root(), seq.join("2x"));
    let sizes: Vec<(u32, u32)> = cap
        .cameras()
        .iter()
        .map(|c| (c.camera.width, c.camera.height))
        .collect();
    assert_eq!(sizes, [(6, 4), (6, 4), (4, 6)]);
    // The calibration keeps full-size w, h; the camera is the full one downscaled.
    assert_eq!(cap.calibration().rows()[2].width, 8);
    let full = fake.calibration().camera("Cam003", 1).unwrap();
    let c = cap.cameras()[2].camera;
    assert!((c.fx - full.fx / 2.0).abs() < 1e-4 && (c.cy - full.cy / 2.0).abs() < 1e-4);
    let v = cap.view(0, 2).unwrap();
    assert_eq!(v.image.shape(), &[6, 4, 3]);
    let body = cap.body().expect("smpl_params.npz beside the scale folder");
    assert_eq!(body.frame_count(), 3);
    assert!((body.transl()[[2, 1]] - 0.07).abs() < 1e-6);

    // Opening the scale folder itself infers the scale from its name.
    let cap2 = open(&seq.join("2x")).unwrap();
    assert_eq!(cap2.scale(), 2);
    assert_eq!(cap2.cameras()[0].camera.width, 6);

    // Scale 1 on the 2x folder: images are half the calibration size.
    let opts1 = CaptureOptions {
        scale: Some(1),
        ..Default::default()
    };
    let err = open_err(
        &seq.join("2x"),
        &opts1,
        &rgb_path(&seq.join("2x"), "Cam001", 0, "png"),
    );
    assert!(err.contains("12x8") && err.contains("6x4"), "{err}");

    // A scale with no folder and no calibration.csv here.
    let opts4 = CaptureOptions {
        scale: Some(4),
        ..Default::default()
    };
    let err = Capture::open(&seq, &opts4).unwrap_err().to_string();
    assert!(
        err.contains("calibration.csv") && err.contains("2x"),
        "{err}"
    );
}

#[test]
fn smpl_params_shorter_than_the_frames_is_rejected() {
    let tmp = TempDir::new("smplshort");
    let seq = tmp.0.join("Sequence1");
    write_actorshq_2x(&seq, 2);
    let opts = CaptureOptions {
        scale: Some(2),
        ..Default::default()
    };
    let err = open_err(&seq, &opts, &seq.join("smpl_params.npz"));
    assert!(err.contains("frame 2"), "{err}");
}

#[test]
fn camera_selection_by_name_and_index_keeps_order() {
    let tmp = TempDir::new("select");
    Fake::new(three_cams()).write(&tmp.0);
    let opts = CaptureOptions {
        cameras: Some(pica::capture::options::parse_camera_list("Cam003,0").unwrap()),
        ..Default::default()
    };
    let cap = Capture::open(&tmp.0, &opts).unwrap();
    let names: Vec<&str> = cap.cameras().iter().map(|c| c.name.as_str()).collect();
    assert_eq!(names, ["Cam003", "Cam001"]);
    assert_eq!(cap.cameras()[0].calibration_index, 2);
    assert_eq!(cap.view(0, 0).unwrap().image.shape(), &[12, 8, 3]);

    for bad in ["Cam009", "5", "Cam001,0"] {
        let opts = CaptureOptions {
            cameras: Some(pica::capture::options::parse_camera_list(bad).unwrap()),
            ..Default::default()
        };
        assert!(Capture::open(&tmp.0, &opts).is_err(), "{bad} accepted");
    }
}

#[test]
fn frame_ranges_select_start_end_step() {
    let tmp = TempDir::new("frames");
    let mut fake = Fake::new(ring(2, 6, 4));
    fake.frames = vec![0, 1, 2, 3, 4];
    fake.cloth = false;
    fake.write(&tmp.0);
    let frames = |s: &str| {
        let opts = CaptureOptions {
            frames: s.parse().unwrap(),
            ..Default::default()
        };
        Capture::open(&tmp.0, &opts).map(|c| c.frames().to_vec())
    };
    assert_eq!(frames(":").unwrap(), [0, 1, 2, 3, 4]);
    assert_eq!(frames("1:").unwrap(), [1, 2, 3, 4]);
    assert_eq!(frames("1:4").unwrap(), [1, 2, 3]);
    assert_eq!(frames("0:5:2").unwrap(), [0, 2, 4]);
    assert_eq!(frames("1::3").unwrap(), [1, 4]);
    assert_eq!(frames("3").unwrap(), [3]);
    assert!(frames("0:9").is_err(), "end past the last frame");
    assert!(frames("7:").is_err(), "no frame selected");
    assert!("0:3:0".parse::<FrameRange>().is_err());
    assert!("4:2".parse::<FrameRange>().is_err());
    assert!("a:b".parse::<FrameRange>().is_err());
    assert!("1:2:3:4".parse::<FrameRange>().is_err());

    // A frame missing in one camera outside the range does not matter.
    std::fs::remove_file(rgb_path(&tmp.0, "Cam002", 4, "png")).unwrap();
    assert_eq!(frames("0:4").unwrap(), [0, 1, 2, 3]);
    assert!(frames(":").is_err());
}

/// A one-frame ring capture of `n` 4×4 cameras (with enough cameras for the siggraph preset).
fn ring_capture(name: &str, n: usize) -> TempDir {
    let tmp = TempDir::new(name);
    let mut fake = Fake::new(ring(n, 4, 4));
    fake.frames = vec![0];
    fake.cloth = false;
    fake.write(&tmp.0);
    tmp
}

fn centers(cap: &Capture) -> Vec<DVec3> {
    cap.cameras()
        .iter()
        .map(|c| cap.calibration().rows()[c.calibration_index].center)
        .collect()
}

#[test]
fn even_split_spreads_training_views_deterministically() {
    let tmp = ring_capture("split", 12);
    let opts = CaptureOptions {
        split: SplitSpec::EvenTrain(4),
        ..Default::default()
    };
    let cap = Capture::open(&tmp.0, &opts).unwrap();
    let split = cap.split().clone();
    // Ring of 12 at 30°: first pick 0, then the opposite camera 6, then 3 (tie with 9, earlier
    // wins), then 9.
    assert_eq!(split.train, [0, 3, 6, 9]);
    assert_eq!(split.test.len(), 8);
    let mut all: Vec<usize> = split.train.iter().chain(&split.test).copied().collect();
    all.sort_unstable();
    assert_eq!(all, (0..12).collect::<Vec<_>>());
    assert_eq!(Capture::open(&tmp.0, &opts).unwrap().split(), &split);

    let c = centers(&cap);
    let spread = min_pairwise_angle(&c, &split.train);
    let block = min_pairwise_angle(&c, &[0, 1, 2, 3]);
    assert!(
        (spread - std::f64::consts::FRAC_PI_2).abs() < 1e-4,
        "{spread}"
    );
    assert!(spread > 2.5 * block, "{spread} vs contiguous {block}");

    // Every count from 1 to 12 gives that many training cameras, the rest test.
    for n in 1..=12 {
        let opts = CaptureOptions {
            split: SplitSpec::EvenTrain(n),
            ..Default::default()
        };
        let s = Capture::open(&tmp.0, &opts).unwrap().split().clone();
        assert_eq!((s.train.len(), s.test.len()), (n, 12 - n));
    }
    for bad in [0, 13] {
        let opts = CaptureOptions {
            split: SplitSpec::EvenTrain(bad),
            ..Default::default()
        };
        assert!(Capture::open(&tmp.0, &opts).is_err());
    }
}

#[test]
fn explicit_and_siggraph_splits() {
    let tmp = ring_capture("siggraph", 128);
    let test_ids = vec![CameraId::Name("Cam005".into()), CameraId::Index(1)];
    let opts = CaptureOptions {
        split: SplitSpec::TestCameras(test_ids.clone()),
        ..Default::default()
    };
    let cap = Capture::open(&tmp.0, &opts).unwrap();
    assert_eq!(cap.split().test, [1, 4]);
    assert_eq!(cap.split().train.len(), 126);

    let opts = CaptureOptions {
        split: SplitSpec::TrainCameras(test_ids),
        ..Default::default()
    };
    assert_eq!(Capture::open(&tmp.0, &opts).unwrap().split().train, [1, 4]);

    let opts = CaptureOptions {
        split: SplitSpec::SiggraphTest,
        ..Default::default()
    };
    let cap = Capture::open(&tmp.0, &opts).unwrap();
    let test: Vec<&str> = cap
        .split()
        .test
        .iter()
        .map(|&i| cap.cameras()[i].name.as_str())
        .collect();
    assert_eq!(test.len(), SIGGRAPH_TEST_CAMERAS.len());
    assert_eq!(test[0], "Cam001");
    assert_eq!(test[13], "Cam127");
    assert_eq!(cap.split().train.len(), 128 - 14);

    // The preset's cameras must be selected.
    let opts = CaptureOptions {
        cameras: Some(vec![CameraId::Index(0), CameraId::Index(2)]),
        split: SplitSpec::SiggraphTest,
        ..Default::default()
    };
    assert!(Capture::open(&tmp.0, &opts).is_err());
}

#[test]
fn siggraph_split_needs_the_actorshq_rig() {
    let tmp = ring_capture("siggraphsmall", 3);
    let opts = CaptureOptions {
        split: SplitSpec::SiggraphTest,
        ..Default::default()
    };
    open_err(&tmp.0, &opts, &tmp.0.join("calibration.csv"));
}

fn broken(name: &str) -> (TempDir, Fake) {
    let tmp = TempDir::new(name);
    let fake = Fake::new(three_cams());
    fake.write(&tmp.0);
    (tmp, fake)
}

#[test]
fn camera_without_image_folder_is_rejected() {
    let (tmp, _) = broken("nofolder");
    std::fs::remove_dir_all(tmp.0.join("rgbs/Cam002")).unwrap();
    let err = open_err(
        &tmp.0,
        &CaptureOptions::default(),
        &tmp.0.join("rgbs/Cam002"),
    );
    assert!(err.contains("camera Cam002"), "{err}");
}

#[test]
fn frame_missing_in_one_camera_is_rejected() {
    let (tmp, _) = broken("noframe");
    let missing = rgb_path(&tmp.0, "Cam003", 1, "png");
    std::fs::remove_file(&missing).unwrap();
    let err = open_err(&tmp.0, &CaptureOptions::default(), &missing);
    assert!(err.contains("frame 1"), "{err}");
}

#[test]
fn image_size_disagreeing_with_calibration_is_rejected() {
    let (tmp, _) = broken("badsize");
    let path = rgb_path(&tmp.0, "Cam002", 0, "png");
    RgbImage::new(11, 8).save(&path).unwrap();
    let err = open_err(&tmp.0, &CaptureOptions::default(), &path);
    assert!(err.contains("12x8") && err.contains("11x8"), "{err}");

    // A wrong size in a middle frame: found by the full header check, or when the view is read.
    let (tmp, _) = broken("badsize-mid");
    let path = mask_path(&tmp.0, "Cam001", 1);
    GrayImage::new(12, 9).save(&path).unwrap();
    let cap = open(&tmp.0).expect("sampled header check reads the first and last frame only");
    let err = cap.view(1, 0).unwrap_err().to_string();
    assert!(err.contains(&path.display().to_string()), "{err}");
    let all = CaptureOptions {
        header_check: HeaderCheck::All,
        ..Default::default()
    };
    open_err(&tmp.0, &all, &path);
}

#[test]
fn missing_mask_is_rejected() {
    let (tmp, _) = broken("nomask");
    let path = mask_path(&tmp.0, "Cam001", 2);
    std::fs::remove_file(&path).unwrap();
    let err = open_err(&tmp.0, &CaptureOptions::default(), &path);
    assert!(err.contains("mask"), "{err}");

    let (tmp, _) = broken("nomaskdir");
    std::fs::remove_dir_all(tmp.0.join("masks/Cam003")).unwrap();
    open_err(
        &tmp.0,
        &CaptureOptions::default(),
        &tmp.0.join("masks/Cam003"),
    );
}

#[test]
fn cloth_masks_for_some_cameras_only_are_rejected() {
    let (tmp, _) = broken("clothpartial");
    std::fs::remove_dir_all(tmp.0.join("cloth_masks/Cam002")).unwrap();
    let err = open_err(
        &tmp.0,
        &CaptureOptions::default(),
        &tmp.0.join("cloth_masks/Cam002"),
    );
    assert!(err.contains("Cam002"), "{err}");

    let (tmp, _) = broken("clothframe");
    let path = cloth_path(&tmp.0, "Cam003", 0);
    std::fs::remove_file(&path).unwrap();
    open_err(&tmp.0, &CaptureOptions::default(), &path);
}

#[test]
fn corrupt_image_and_calibration_are_rejected() {
    let (tmp, _) = broken("corrupt");
    let path = rgb_path(&tmp.0, "Cam001", 0, "png");
    std::fs::write(&path, b"not a png").unwrap();
    open_err(&tmp.0, &CaptureOptions::default(), &path);

    let (tmp, _) = broken("badcalib");
    let calib = tmp.0.join("calibration.csv");
    std::fs::write(&calib, "name,w,h\nCam001,1,2\n").unwrap();
    open_err(&tmp.0, &CaptureOptions::default(), &calib);

    let empty = TempDir::new("empty");
    open_err(
        &empty.0,
        &CaptureOptions::default(),
        &empty.0.join("calibration.csv"),
    );
}

#[test]
fn cli_capture_info_prints_cameras_frames_sizes_and_split() {
    let tmp = TempDir::new("cli");
    let seq = tmp.0.join("Sequence1");
    write_actorshq_2x(&seq, 3);
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_pica"))
        .args(["capture", "info"])
        .arg(&seq)
        .args(["--scale", "2", "--train-count", "2", "--frames", "0:3:2"])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("scale     2x"), "{stdout}");
    assert!(stdout.contains("frames    2 (0..=2 step 2)"), "{stdout}");
    assert!(stdout.contains("split     2 train, 1 test"), "{stdout}");
    assert!(stdout.contains("3 frames of SMPL-X parameters"), "{stdout}");
    let row = |name: &str| {
        stdout
            .lines()
            .find(|l| l.starts_with(name))
            .unwrap_or_else(|| panic!("no row for {name}: {stdout}"))
            .to_string()
    };
    assert!(row("Cam001").contains("6x4") && row("Cam001").contains("landscape"));
    assert!(row("Cam003").contains("4x6") && row("Cam003").contains("portrait"));
    assert_eq!(stdout.lines().filter(|l| l.contains(" train ")).count(), 2);

    // A broken capture: non-zero exit and the file named on stderr.
    std::fs::remove_file(mask_path(&seq.join("2x"), "Cam002", 1)).unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_pica"))
        .args(["capture", "info"])
        .arg(&seq)
        .args(["--scale", "2"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("Cam002_mask000001.png"), "{stderr}");
}

#[test]
fn writer_then_reader_round_trips_quantised_values() {
    use pica::capture::{CaptureWriter, RgbFormat};
    let tmp = TempDir::new("writer");
    let cams = three_cams();
    let fake = Fake::new(three_cams());
    let writer = CaptureWriter::new(&tmp.0, RgbFormat::Png);
    writer.write_calibration(&fake.calibration()).unwrap();
    let image_of = |ci: usize, f: u32, w: usize, h: usize| {
        ndarray::Array3::from_shape_fn((h, w, 3), |(y, x, k)| {
            // Off-grid values and out-of-range ones (clamped on write).
            ((x * 3 + y * 5 + k * 7 + ci + f as usize) as f32 * 0.0371) - 0.1
        })
    };
    let mask_of =
        |w: usize, h: usize| Array2::from_shape_fn((h, w), |(y, x)| (x + 2 * y) as f32 / 30.0);
    for (ci, c) in cams.iter().enumerate() {
        let (w, h) = (c.width as usize, c.height as usize);
        for f in 0..2 {
            let p = writer
                .write_rgb(&c.name, f, &image_of(ci, f, w, h))
                .unwrap();
            assert_eq!(p, rgb_path(&tmp.0, &c.name, f, "png"));
            writer.write_mask(&c.name, f, &mask_of(w, h)).unwrap();
            writer.write_cloth_mask(&c.name, f, &mask_of(w, h)).unwrap();
        }
    }
    let cap = open(&tmp.0).unwrap();
    assert_eq!(cap.frames(), &[0, 1]);
    for (ci, c) in cams.iter().enumerate() {
        let (w, h) = (c.width as usize, c.height as usize);
        let v = cap.view(1, ci).unwrap();
        let want = image_of(ci, 1, w, h);
        for (got, want) in v.image.iter().zip(want.iter()) {
            let q = (want.clamp(0.0, 1.0) * 255.0).round() / 255.0;
            assert_eq!(*got, q);
        }
        let m = mask_of(w, h);
        for (got, want) in v.cloth_mask.unwrap().iter().zip(m.iter()) {
            assert!((got - want.min(1.0)).abs() <= 0.5 / 255.0 + 1e-6);
        }
    }
    // Shapes are checked.
    assert!(
        writer
            .write_rgb("Cam001", 5, &ndarray::Array3::zeros((4, 4, 4)))
            .is_err()
    );
}

#[test]
fn sixteen_bit_masks_are_divided_by_65535() {
    let tmp = TempDir::new("mask16");
    let mut fake = Fake::new(ring(1, 6, 4));
    fake.frames = vec![0];
    fake.cloth = false;
    fake.write(&tmp.0);
    image::ImageBuffer::<Luma<u16>, Vec<u16>>::from_fn(6, 4, |x, y| {
        Luma([(x * 10000 + y * 1000) as u16])
    })
    .save(mask_path(&tmp.0, "Cam001", 0))
    .unwrap();
    let v = open(&tmp.0).unwrap().view(0, 0).unwrap();
    for y in 0..4 {
        for x in 0..6 {
            assert_eq!(v.mask[[y, x]], (x * 10000 + y * 1000) as f32 / 65535.0);
        }
    }
}
