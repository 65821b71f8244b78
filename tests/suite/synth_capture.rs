//! The synthetic capture generator (`pica synth`, issue #5) on `configs/synth-tiny.toml`: the
//! folder it writes is a valid ActorsHQ capture (calibration round trip, `Capture::open`,
//! held-out folder), its images agree with its ground truth (projected body and cloth vertices
//! land on the rendered silhouette; masks vs RGB; cloth masks inside the foreground), the
//! ground-truth cloth stays outside the body (checked by ray parity, independently of the
//! solver's own contact code), the same config and seed give the same bytes, and bad configs
//! give errors naming the key.

use crate::common;

use glam::{DVec3, Vec2, Vec3};
use pica::body::BodyModel;
use pica::capture::{Calibration, Capture, CaptureOptions};
use pica::io::npz::NpzArchive;
use pica::synth::capture::config::{GarmentKind, SynthConfig};
use pica::synth::capture::subject::decimate_body;
use pica::synth::capture::{SynthReport, generate};
use pica::synth::motion::smpl_params::smplx_to_model;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

pub(crate) const TINY: &str = "configs/synth-tiny.toml";

pub(crate) fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("pica-synth-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

pub(crate) fn tiny_config(overrides: &[&str]) -> SynthConfig {
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    SynthConfig::load(Some(Path::new(TINY)), &o).expect("tiny config loads")
}

/// The tiny capture, generated once for the whole file.
pub(crate) fn tiny() -> &'static (PathBuf, SynthReport) {
    static DIR: OnceLock<(PathBuf, SynthReport)> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = scratch("tiny");
        let report = generate(&tiny_config(&[]), &dir, false).expect("tiny capture generates");
        (dir, report)
    })
}

fn read_grey(path: &Path) -> (u32, u32, Vec<u8>) {
    let img = image::open(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .to_luma8();
    (img.width(), img.height(), img.into_raw())
}

fn read_rgb(path: &Path) -> (u32, u32, Vec<u8>) {
    let img = image::open(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .to_rgb8();
    (img.width(), img.height(), img.into_raw())
}

/// `[T][V]` points of a `(T, V, 3)` float array.
fn frames(npz: &mut NpzArchive, name: &str) -> Vec<Vec<Vec3>> {
    let a = npz.f32(name).unwrap();
    let (t, v) = (a.shape()[0], a.shape()[1]);
    (0..t)
        .map(|i| {
            (0..v)
                .map(|j| Vec3::new(a[[i, j, 0]], a[[i, j, 1]], a[[i, j, 2]]))
                .collect()
        })
        .collect()
}

fn faces(npz: &mut NpzArchive, name: &str) -> Vec<[u32; 3]> {
    let a = npz.i64(name).unwrap();
    (0..a.shape()[0])
        .map(|f| [a[[f, 0]] as u32, a[[f, 1]] as u32, a[[f, 2]] as u32])
        .collect()
}

#[test]
fn calibration_round_trips_and_aims_every_camera_at_the_subject() {
    let (dir, report) = tiny();
    let path = dir.join("calibration.csv");
    let calib = Calibration::read(&path).unwrap();
    assert_eq!(calib.len(), 6);
    let names: Vec<&str> = calib.names().collect();
    assert_eq!(
        names,
        ["Cam001", "Cam002", "Cam003", "Cam004", "Cam005", "Cam006"]
    );
    // Text round trip.
    let again = Calibration::parse(&path, &calib.to_csv()).unwrap();
    assert_eq!(again, calib);
    // Semantics of the ActorsHQ conventions: every camera centre lies on the rig sphere, the
    // aim point projects onto the principal point, and world up points up in the image.
    let aim = Vec3::from(report.camera_aim);
    for (name, cam) in calib.cameras(1).unwrap() {
        assert_eq!((cam.width, cam.height), (64, 64), "{name}");
        let d = (cam.center() - aim).length();
        assert!((d - report.camera_distance).abs() < 1e-3, "{name}: {d}");
        let p = cam.project(aim).unwrap();
        assert!((p - Vec2::new(32.0, 32.0)).length() < 1e-2, "{name}: {p}");
        let above = cam.project(aim + Vec3::Y * 0.1).unwrap();
        assert!(above.y < p.y - 1.0, "{name}: +Y must be up in the image");
    }
}

#[test]
fn projected_ground_truth_lands_on_the_rendered_silhouette() {
    let (dir, _) = tiny();
    let calib = Calibration::read(dir.join("calibration.csv")).unwrap();
    let mut npz = NpzArchive::open(dir.join("ground_truth/cloth.npz")).unwrap();
    let body = frames(&mut npz, "body_positions");
    let cloth = frames(&mut npz, "cloth_positions");
    for (name, cam) in calib.cameras(1).unwrap() {
        for t in [0usize, 4, 7] {
            let mask_path = dir.join(format!("masks/{name}/{name}_mask{t:06}.png"));
            let (w, h, mask) = read_grey(&mask_path);
            let at = |x: i64, y: i64| {
                if x < 0 || y < 0 || x >= w as i64 || y >= h as i64 {
                    0
                } else {
                    mask[(y as u32 * w + x as u32) as usize]
                }
            };
            let (mut lo, mut hi) = (Vec2::splat(f32::INFINITY), Vec2::splat(f32::NEG_INFINITY));
            for p in body[t].iter().chain(&cloth[t]) {
                let q = cam.project(*p).unwrap();
                lo = lo.min(q);
                hi = hi.max(q);
                let (x, y) = (q.x.floor() as i64, q.y.floor() as i64);
                let covered = (-1..=1).any(|dy| (-1..=1).any(|dx| at(x + dx, y + dy) > 0));
                assert!(
                    covered,
                    "{name} frame {t}: vertex {p} projects to {q}, outside the mask"
                );
            }
            // The mask's extent is the projected vertices' extent (within a pixel).
            let (mut mlo, mut mhi) = (Vec2::splat(f32::INFINITY), Vec2::splat(f32::NEG_INFINITY));
            for y in 0..h {
                for x in 0..w {
                    if mask[(y * w + x) as usize] > 0 {
                        mlo = mlo.min(Vec2::new(x as f32, y as f32));
                        mhi = mhi.max(Vec2::new(x as f32 + 1.0, y as f32 + 1.0));
                    }
                }
            }
            assert!(
                (mlo - lo).abs().max_element() < 1.0 && (mhi - hi).abs().max_element() < 1.0,
                "{name} frame {t}: mask box {mlo}..{mhi}, projected vertices {lo}..{hi}"
            );
        }
    }
}

/// Checks rgb/mask/cloth-mask agreement of every image of the capture at `root`.
fn check_images(root: &Path) -> (usize, usize) {
    let calib = Calibration::read(root.join("calibration.csv")).unwrap();
    let (mut cloth_px, mut body_px) = (0, 0);
    for name in calib.names() {
        let rgb_dir = root.join("rgbs").join(name);
        let mut files: Vec<_> = std::fs::read_dir(&rgb_dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        files.sort();
        assert!(!files.is_empty());
        for f in files {
            let frame = &f[f.len() - 10..f.len() - 4];
            let (w, h, rgb) = read_rgb(&rgb_dir.join(&f));
            let (_, _, mask) =
                read_grey(&root.join(format!("masks/{name}/{name}_mask{frame}.png")));
            let (_, _, cm) =
                read_grey(&root.join(format!("cloth_masks/{name}/{name}_clothmask{frame}.png")));
            assert_eq!(mask.len(), (w * h) as usize);
            for i in 0..mask.len() {
                let c = &rgb[3 * i..3 * i + 3];
                if mask[i] == 0 {
                    assert_eq!(c, [0, 0, 0], "{name} {f}: colour outside the mask at {i}");
                }
                if mask[i] == 255 {
                    assert!(
                        c.iter().any(|&v| v > 0),
                        "{name} {f}: black inside the mask at {i}"
                    );
                }
                assert!(
                    cm[i] <= mask[i],
                    "{name} {f}: cloth mask above the mask at {i}"
                );
                if cm[i] == 255 {
                    cloth_px += 1;
                }
                if mask[i] == 255 && cm[i] == 0 {
                    body_px += 1;
                }
            }
        }
    }
    (cloth_px, body_px)
}

/// [`check_images`] on the training and the held-out capture of `dir`; both show more than 500
/// garment and 500 skin pixels.
fn assert_images_show_garment_and_skin(dir: &Path) {
    for root in [dir.to_path_buf(), dir.join("ground_truth/heldout")] {
        let (cloth, body) = check_images(&root);
        // Both the garment and the skin are seen.
        assert!(
            cloth > 500 && body > 500,
            "{}: {cloth} cloth, {body} body pixels",
            root.display()
        );
    }
}

#[test]
fn masks_agree_with_rgb_and_cloth_masks_lie_inside_the_foreground() {
    let (dir, _) = tiny();
    assert_images_show_garment_and_skin(dir);
}

#[test]
fn rendered_appearance_is_textured_not_flat() {
    let (dir, _) = tiny();
    let (_, _, rgb) = read_rgb(&dir.join("rgbs/Cam001/Cam001_rgb000000.png"));
    let (_, _, mask) = read_grey(&dir.join("masks/Cam001/Cam001_mask000000.png"));
    let mut colours = std::collections::BTreeSet::new();
    for i in 0..mask.len() {
        if mask[i] == 255 {
            colours.insert([rgb[3 * i] / 8, rgb[3 * i + 1] / 8, rgb[3 * i + 2] / 8]);
        }
    }
    assert!(
        colours.len() > 40,
        "only {} distinct colours",
        colours.len()
    );
}

/// Ray-parity inside test against a closed triangle mesh (Möller–Trumbore, one fixed ray).
fn inside(p: DVec3, pos: &[Vec3], faces: &[[u32; 3]]) -> bool {
    let d = DVec3::new(0.5377, 0.7165, 0.4443).normalize();
    let mut hits = 0;
    for f in faces {
        let [a, b, c] = f.map(|i| pos[i as usize].as_dvec3());
        let (e1, e2) = (b - a, c - a);
        let q = d.cross(e2);
        let det = e1.dot(q);
        if det.abs() < 1e-14 {
            continue;
        }
        let s = p - a;
        let u = s.dot(q) / det;
        let r = s.cross(e1);
        let v = d.dot(r) / det;
        let t = e2.dot(r) / det;
        if u >= 0.0 && v >= 0.0 && u + v <= 1.0 && t > 0.0 {
            hits += 1;
        }
    }
    hits % 2 == 1
}

fn distance_to_mesh(p: DVec3, pos: &[Vec3], faces: &[[u32; 3]]) -> f64 {
    let mesh = pica::geometry::Mesh::new(pos.to_vec(), faces.to_vec()).unwrap();
    pica::geometry::closest_point_brute_force(&mesh, p.as_vec3())
        .unwrap()
        .distance as f64
}

/// Stated tolerance: no free cloth vertex of the ground truth is more than 3 mm inside the body.
const PENETRATION_TOLERANCE: f64 = 3e-3;

#[test]
fn ground_truth_cloth_stays_outside_the_body() {
    let (dir, _) = tiny();
    assert_ground_truth_outside_the_body(dir, "cloth");
    // The generator's own figures agree and are within the same tolerance.
    let (_, report) = tiny();
    for s in [&report.train, &report.heldout] {
        assert!(
            s.penetration.max_cloth_depth <= PENETRATION_TOLERANCE,
            "{:?}",
            s.penetration
        );
        assert!(
            s.penetration.mean_body_vertex_fraction <= 0.02,
            "{:?}",
            s.penetration
        );
        assert_eq!(s.penetration_per_frame.len(), s.frames);
    }
}

#[test]
fn ground_truth_files_are_consistent() {
    let (dir, report) = tiny();
    // The body model used, with the smpl_params joint layout.
    let model = BodyModel::load_npz(dir.join("body_model.npz")).unwrap();
    assert_eq!(model.faces.len(), report.body_faces);
    let template = pica::geometry::read_obj(&dir.join("garment_template.obj")).unwrap();
    let rest = pica::geometry::read_obj(&dir.join("ground_truth/garment_rest.obj")).unwrap();
    assert_eq!(template, rest);
    assert!(template.uvs.is_some());
    // cloth.npz reads with `pica cloth eval`'s reader and matches the template.
    let seq =
        pica::cloth::eval::EvalSequence::load_npz(dir.join("ground_truth/cloth.npz")).unwrap();
    assert_eq!(seq.frame_count(), 8);
    assert_eq!(seq.rest.len(), template.mesh.vertex_count());
    for (a, b) in seq.rest.iter().zip(&template.mesh.positions) {
        assert!((a.as_vec3() - *b).length() < 1e-6);
    }
    let body = seq.body.as_ref().unwrap();
    assert_eq!(body.frames[0].len(), model.vertex_count());
    // Frame 0 is the rest pose: the ground-truth body there is the template.
    for (v, p) in body.frames[0].iter().enumerate() {
        let r = model.v_template.row(v);
        assert!((p.as_vec3() - Vec3::new(r[0], r[1], r[2])).length() < 1e-5);
    }
    let mat: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("ground_truth/material.json")).unwrap())
            .unwrap();
    let rho: Vec<f32> = serde_json::from_value(mat["rho"].clone()).unwrap();
    assert_eq!(rho, seq.material.unwrap().to_array().to_vec());
    // Clean and written parameters are the same without noise, and load for the model.
    let clean = std::fs::read(dir.join("ground_truth/smpl_params.npz")).unwrap();
    let written = std::fs::read(dir.join("smpl_params.npz")).unwrap();
    assert_eq!(clean, written);
    let params = pica::body::load_smpl_params(dir.join("smpl_params.npz"))
        .and_then(|s| smplx_to_model(&s, &model));
    // The clean parameters drive the body model to the ground-truth body.
    let params = params.unwrap();
    #[allow(deprecated)]
    let device = burn::tensor::Device::ndarray();
    for t in [3usize, 7] {
        let posed = pica::body::posed_mesh(&model, &params.frame(t).unwrap(), &device).unwrap();
        for (p, q) in posed.positions.iter().zip(&body.frames[t]) {
            assert!((*p - q.as_vec3()).length() < 1e-4, "frame {t}: {p} vs {q}");
        }
    }
}

#[test]
fn generated_folders_open_with_the_capture_reader() {
    let (dir, _) = tiny();
    let cap = Capture::open(dir, &CaptureOptions::default()).unwrap();
    assert_eq!(cap.cameras().len(), 6);
    assert_eq!(cap.frames(), (0..8).collect::<Vec<u32>>());
    assert!(cap.has_cloth_masks());
    assert_eq!(cap.body().map(|b| b.frame_count()), Some(8));
    let view = cap.view(3, 2).unwrap();
    assert_eq!(view.image.dim(), (64, 64, 3));
    assert!(view.cloth_mask.is_some());

    let held = Capture::open(dir.join("ground_truth/heldout"), &CaptureOptions::default()).unwrap();
    assert_eq!(held.cameras().len(), 3);
    assert_eq!(held.frames().len(), 6);
    assert_eq!(held.body().map(|b| b.frame_count()), Some(6));
    // Held-out cameras are cameras of the rig, with the same calibration.
    for c in held.cameras() {
        let i = cap.camera_position(&c.name).expect("a rig camera");
        assert_eq!(cap.cameras()[i].camera, c.camera);
    }
    assert!(held.view(5, 0).is_ok());
}

pub(crate) fn without_timings(bytes: &[u8]) -> serde_json::Value {
    let mut v: serde_json::Value = serde_json::from_slice(bytes).unwrap();
    v.as_object_mut().unwrap().remove("timings");
    v
}

#[test]
fn same_config_and_seed_give_the_same_bytes_and_noise_follows_the_seed() {
    let noisy = [
        "noise.pose_std=0.02",
        "noise.transl_std=0.01",
        "runtime.seed=7",
    ];
    let (a, b) = (scratch("seed-a"), scratch("seed-b"));
    generate(&tiny_config(&noisy), &a, false).unwrap();
    generate(&tiny_config(&noisy), &b, false).unwrap();
    let (fa, fb) = (common::all_files(&a), common::all_files(&b));
    assert_eq!(fa.keys().collect::<Vec<_>>(), fb.keys().collect::<Vec<_>>());
    assert!(fa.len() > 200, "{} files", fa.len());
    for (path, bytes) in &fa {
        if path == Path::new("synth.json") {
            assert_eq!(without_timings(bytes), without_timings(&fb[path]));
        } else {
            assert!(
                bytes == &fb[path],
                "{} differs between runs",
                path.display()
            );
        }
    }
    // The noise changes only the written parameters: images and ground truth match the
    // noise-free capture, the written smpl_params differ from the clean ones by about σ.
    let clean = common::all_files(&tiny().0);
    for (path, bytes) in &fa {
        let p = path.to_string_lossy();
        if p.ends_with("smpl_params.npz") && !p.starts_with("ground_truth/smpl_params") {
            assert!(bytes != &clean[path], "{p}: noise had no effect");
        } else if p != "synth.json" {
            assert!(
                bytes == &clean[path],
                "{p}: differs from the noise-free capture"
            );
        }
    }
    let model = BodyModel::load_npz(a.join("body_model.npz")).unwrap();
    let noisy_seq = pica::body::load_smpl_params(a.join("smpl_params.npz"))
        .and_then(|s| smplx_to_model(&s, &model))
        .unwrap();
    let clean_seq = pica::body::load_smpl_params(a.join("ground_truth/smpl_params.npz"))
        .and_then(|s| smplx_to_model(&s, &model))
        .unwrap();
    let d: Vec<f32> = noisy_seq
        .transl()
        .iter()
        .zip(clean_seq.transl().iter())
        .map(|(x, y)| x - y)
        .collect();
    let rms = (d.iter().map(|v| v * v).sum::<f32>() / d.len() as f32).sqrt();
    assert!(
        (0.005..0.02).contains(&rms),
        "translation noise rms {rms}, σ = 0.01"
    );
    // Another seed, other noise.
    let c = scratch("seed-c");
    generate(
        &tiny_config(&[
            "noise.pose_std=0.02",
            "noise.transl_std=0.01",
            "runtime.seed=8",
        ]),
        &c,
        false,
    )
    .unwrap();
    assert!(std::fs::read(c.join("smpl_params.npz")).unwrap() != fa[Path::new("smpl_params.npz")]);
    for d in [a, b, c] {
        let _ = std::fs::remove_dir_all(d);
    }
}

fn config_error(overrides: &[&str]) -> String {
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    SynthConfig::load(Some(Path::new(TINY)), &o)
        .expect_err("a bad config must be refused")
        .to_string()
}

#[test]
fn bad_configs_give_errors_naming_the_key() {
    for (set, key) in [
        ("cameras.count=0", "cameras.count"),
        ("cameras.focal=-1", "cameras.focal"),
        ("render.supersample=0", "render.supersample"),
        ("render.format=\"bmp\"", "render.format"),
        ("motion.train=\"dance\"", "motion.train"),
        ("motion.train_frames=1", "motion.train_frames"),
        ("heldout.cameras=7", "heldout.cameras"),
        ("cloth.material.density=0", "cloth.material.density"),
        ("cloth.solver.substeps=0", "cloth.solver.substeps"),
        ("noise.pose_std=-0.1", "noise.pose_std"),
        ("subject.skin=[2.0, 0.5, 0.5]", "subject.skin"),
        ("garment.kind=\"cape\"", "garment.kind"),
        ("garment.segments=2", "garment.segments"),
    ] {
        let e = config_error(&[set]);
        assert!(e.contains(key) && e.contains(TINY), "--set {set}: {e}");
    }
    let e = config_error(&["cameras.colour=3"]);
    assert!(e.contains("colour"), "{e}");
    // A missing asset names the file.
    let cfg = tiny_config(&["subject.body=\"assets/body/missing.npz\""]);
    let e = generate(&cfg, &scratch("missing"), false)
        .unwrap_err()
        .to_string();
    assert!(e.contains("missing.npz"), "{e}");
    // A garment without UVs names the file and the `vt` field.
    let dir = scratch("no-uv");
    std::fs::create_dir_all(&dir).unwrap();
    let obj = dir.join("plain.obj");
    std::fs::write(&obj, "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n").unwrap();
    let cfg = tiny_config(&[
        "garment.kind=\"obj\"",
        &format!("garment.path=\"{}\"", obj.display()),
    ]);
    let e = generate(&cfg, &dir.join("out"), false)
        .unwrap_err()
        .to_string();
    assert!(e.contains("plain.obj") && e.contains("vt"), "{e}");
}

#[test]
fn the_demo_config_is_embedded_and_valid() {
    let embedded = SynthConfig::load(None, &[]).unwrap();
    let file = SynthConfig::load(Some(Path::new("configs/synth-demo.toml")), &[]).unwrap();
    assert_eq!(embedded, file);
    assert_eq!(embedded.cameras.count, 24);
    assert_eq!(embedded.subject.body_faces, 5000);
}

#[test]
fn body_decimation_keeps_the_skeleton() {
    let model = BodyModel::load_npz("assets/body/makehuman-test.npz").unwrap();
    let dec = decimate_body(&model, 1200).unwrap();
    assert!(
        (1100..=1200).contains(&dec.faces.len()),
        "{} faces",
        dec.faces.len()
    );
    let (a, b) = (model.rest_joints(), dec.rest_joints());
    for j in 0..model.joint_count() {
        for k in 0..3 {
            assert!((a[[j, k]] - b[[j, k]]).abs() < 1e-4, "joint {j}");
        }
    }
    for row in dec.weights.rows() {
        assert!((row.sum() - 1.0).abs() < 1e-4);
    }
    assert_eq!(dec.shapedirs.shape()[2], model.shapedirs.shape()[2]);
}

#[test]
fn cli_writes_a_capture_and_the_motion_subcommand_still_works() {
    let out = scratch("cli");
    let run = std::process::Command::new(env!("CARGO_BIN_EXE_pica"))
        .args([
            "synth",
            "--config",
            TINY,
            "--quiet",
            "--set",
            "cameras.count=2",
        ])
        .args([
            "--set",
            "heldout.cameras=1",
            "--set",
            "cameras.elevations_deg=[10.0]",
        ])
        .args([
            "--set",
            "motion.train_frames=4",
            "--set",
            "motion.heldout_frames=3",
        ])
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(
        run.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&run.stderr)
    );
    assert!(
        stdout.contains("body vertices through the cloth"),
        "{stdout}"
    );
    let cap = Capture::open(&out, &CaptureOptions::default()).unwrap();
    assert_eq!((cap.cameras().len(), cap.frames().len()), (2, 4));
    assert!(out.join("synth.json").is_file());

    let bad = std::process::Command::new(env!("CARGO_BIN_EXE_pica"))
        .args([
            "synth",
            "--config",
            TINY,
            "--set",
            "cameras.count=0",
            "--out",
        ])
        .arg(out.join("bad"))
        .output()
        .unwrap();
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("cameras.count"));

    let motion = std::process::Command::new(env!("CARGO_BIN_EXE_pica"))
        .args([
            "synth",
            "motion",
            "--model",
            "assets/body/makehuman-test.npz",
            "--kind",
            "walk",
        ])
        .args(["--frames", "5", "--out"])
        .arg(out.join("walk.npz"))
        .output()
        .unwrap();
    assert!(
        motion.status.success(),
        "{}",
        String::from_utf8_lossy(&motion.stderr)
    );
    assert!(out.join("walk.npz").is_file());
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn flared_skirt_clears_the_rest_body_and_faces_outward() {
    let model = BodyModel::load_npz("assets/body/makehuman-test.npz").unwrap();
    let cfg = pica::synth::capture::config::GarmentConfig::default();
    let skirt = pica::synth::capture::flared::flared_skirt(&model, &cfg).unwrap();
    let m = &skirt.mesh;
    assert_eq!(m.vertex_count(), (cfg.rows + 1) * cfg.segments);
    assert_eq!(m.face_count(), 2 * cfg.rows * cfg.segments);
    let body = model.template_mesh();
    for p in &m.positions {
        assert!(
            !inside(p.as_dvec3(), &body.positions, &body.faces),
            "skirt vertex {p} inside the body"
        );
    }
    // Outward winding: every face normal points away from the skirt's vertical axis.
    let axis = m.positions.iter().fold(Vec3::ZERO, |a, p| a + *p) / m.vertex_count() as f32;
    for (f, n) in m.face_normals().iter().enumerate() {
        let [a, b, c] = m.triangle(f);
        let r = (a + b + c) / 3.0 - axis;
        assert!(
            n.dot(Vec3::new(r.x, 0.0, r.z)) > 0.0,
            "face {f} faces inward"
        );
    }
    // The hem is wider than the waist by the flare, and every UV lies in [0, 1]².
    let ring_radius = |k: usize| {
        (0..cfg.segments)
            .map(|a| {
                let p = m.positions[k * cfg.segments + a] - axis;
                Vec2::new(p.x, p.z).length()
            })
            .sum::<f32>()
            / cfg.segments as f32
    };
    assert!(ring_radius(cfg.rows) >= ring_radius(0) + cfg.flare as f32 - 1e-4);
    let uv = skirt.uvs.unwrap();
    assert!(
        uv.coords
            .iter()
            .all(|c| (0.0..=1.0).contains(&c.x) && (0.0..=1.0).contains(&c.y))
    );
}

/// The tiny capture wearing the procedural sleeveless top, generated once for the file.
fn tiny_top() -> &'static (PathBuf, SynthReport) {
    static DIR: OnceLock<(PathBuf, SynthReport)> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = scratch("tiny-top");
        let report = generate(&tiny_config(&["garment.kind=\"top\""]), &dir, false)
            .expect("tiny capture with a top generates");
        (dir, report)
    })
}

/// Arm vertices judged by joint names alone (cmu_mb: `*Arm`, `*ForeArm`, `*Hand*`, `*Finger*`,
/// `*Thumb`): weighted ≥ ½ to such joints. Independent of the library's skeleton roles.
fn arm_vertices_by_name(model: &BodyModel) -> Vec<bool> {
    let arm: Vec<bool> = model
        .joint_names
        .iter()
        .map(|n| {
            ["Arm", "Hand", "Finger", "Thumb"]
                .iter()
                .any(|k| n.contains(k))
        })
        .collect();
    assert!(
        arm.iter().filter(|&&a| a).count() >= 6,
        "{:?}",
        model.joint_names
    );
    (0..model.vertex_count())
        .map(|v| {
            (0..model.joint_count())
                .filter(|&j| arm[j])
                .map(|j| model.weights[[v, j]])
                .sum::<f32>()
                >= 0.5
        })
        .collect()
}

/// The tube's radius about `axis` at angle `t` on the ring nearest to height `y` (linear
/// between the ring's two vertices around `t`), for a `(rows + 1) × segments` ring grid.
fn tube_radius(m: &pica::geometry::Mesh, segs: usize, axis: Vec2, y: f32, t: f32) -> f32 {
    let rows = m.vertex_count() / segs - 1;
    let (top, hem) = (m.positions[0].y, m.positions[rows * segs].y);
    let k = (((top - y) / (top - hem)) * rows as f32)
        .round()
        .clamp(0.0, rows as f32) as usize;
    let s = t.rem_euclid(std::f32::consts::TAU) / std::f32::consts::TAU * segs as f32;
    let (a, w) = (s.floor() as usize % segs, s.fract());
    let r = |i: usize| {
        let p = m.positions[k * segs + i % segs];
        (Vec2::new(p.x, p.z) - axis).length()
    };
    (1.0 - w) * r(a) + w * r(a + 1)
}

#[test]
fn sleeveless_top_clears_the_rest_body_covers_the_torso_and_faces_outward() {
    let test_body = BodyModel::load_npz("assets/body/makehuman-test.npz").unwrap();
    check_top_on(&test_body, &tiny_config(&["garment.kind=\"top\""]).garment);
    let demo = SynthConfig::load(None, &["garment.kind=\"top\"".into()]).unwrap();
    let demo_body = decimate_body(
        &BodyModel::load_npz(&demo.subject.body).unwrap(),
        demo.subject.body_faces,
    )
    .unwrap();
    check_top_on(&demo_body, &demo.garment);
}

/// The sleeveless top of `cfg` on `model`: clears the rest body, faces outward, spans the
/// torso band from below the armpits to below the hips, encloses the torso and not the arms.
fn check_top_on(model: &BodyModel, cfg: &pica::synth::capture::config::GarmentConfig) {
    let top = pica::synth::capture::top::sleeveless_top(model, cfg).unwrap();
    let m = &top.mesh;
    let segs = cfg.segments;
    assert_eq!(m.vertex_count(), (cfg.rows + 1) * segs);
    assert_eq!(m.face_count(), 2 * cfg.rows * segs);
    let body = model.template_mesh();
    for p in &m.positions {
        assert!(
            !inside(p.as_dvec3(), &body.positions, &body.faces),
            "top vertex {p} inside the body"
        );
    }
    // Every ring is horizontal around one vertical axis (the first ring's centre).
    let axis = (0..segs).fold(Vec2::ZERO, |a, i| {
        a + Vec2::new(m.positions[i].x, m.positions[i].z)
    }) / segs as f32;
    for (f, n) in m.face_normals().iter().enumerate() {
        let [a, b, c] = m.triangle(f);
        let r = (a + b + c) / 3.0;
        assert!(
            n.dot(Vec3::new(r.x - axis.x, 0.0, r.z - axis.y)) > 0.0,
            "face {f} faces inward"
        );
    }
    // Heights: the top edge lies below the armpits (the lowest body vertex where an arm vertex
    // meets a torso vertex), the hem below the hip joints (cmu_mb `LeftUpLeg`/`RightUpLeg`).
    let arm = arm_vertices_by_name(model);
    let armpit = body
        .faces
        .iter()
        .filter(|f| f.iter().any(|&v| arm[v as usize]) && !f.iter().all(|&v| arm[v as usize]))
        .flat_map(|f| f.iter().map(|&v| body.positions[v as usize].y))
        .fold(f32::INFINITY, f32::min);
    let joints = model.rest_joints();
    let joint_y = |name: &str| {
        let j = model.joint_names.iter().position(|n| n == name).unwrap();
        joints[[j, 1]]
    };
    let hips = 0.5 * (joint_y("LeftUpLeg") + joint_y("RightUpLeg"));
    let (y_top, y_hem) = m
        .positions
        .iter()
        .fold((f32::NEG_INFINITY, f32::INFINITY), |(a, b), p| {
            (a.max(p.y), b.min(p.y))
        });
    assert!(
        (y_top - (armpit - cfg.top_below_armpits as f32)).abs() < 1e-4,
        "top edge {y_top}, armpit level {armpit}"
    );
    assert!(
        (y_hem - (hips - cfg.hem_below_hips as f32)).abs() < 1e-4,
        "hem {y_hem}, hips {hips}"
    );
    // Every torso body vertex in the band lies inside the tube (by at least the clearance,
    // less the ring spacing's slack), and no arm vertex there reaches into it.
    let mut torso_in_band = 0;
    for (v, p) in body.positions.iter().enumerate() {
        if p.y > y_top || p.y < y_hem {
            continue;
        }
        let d = Vec2::new(p.x, p.z) - axis;
        let r = tube_radius(m, segs, axis, p.y, d.y.atan2(d.x));
        if arm[v] {
            assert!(
                d.length() > r,
                "arm vertex {v} at {p} inside the top (r = {r})"
            );
        } else {
            torso_in_band += 1;
            assert!(
                d.length() < r,
                "torso vertex {v} at {p} outside the top (r = {r})"
            );
        }
    }
    assert!(
        torso_in_band > 100,
        "{torso_in_band} torso vertices in the band"
    );
    let uv = top.uvs.unwrap();
    assert!(
        uv.coords
            .iter()
            .all(|c| (0.0..=1.0).contains(&c.x) && (0.0..=1.0).contains(&c.y))
    );
}

#[test]
fn simulated_top_stays_outside_the_body_and_its_masks_lie_inside_the_foreground() {
    let (dir, report) = tiny_top();
    assert_eq!(report.config.garment.kind, GarmentKind::Top);
    let template = pica::geometry::read_obj(&dir.join("garment_template.obj")).unwrap();
    assert_eq!(template.groups, ["sleeveless-top"]);
    assert!(report.pinned_vertices >= report.config.garment.segments);
    assert_ground_truth_outside_the_body(dir, "top");
    check_top_penetration_figures(report);
    assert_images_show_garment_and_skin(dir);
}

/// Both ground-truth cloth sequences of a capture (training and held-out motion) keep every free
/// vertex within [`PENETRATION_TOLERANCE`] of the body surface.
fn assert_ground_truth_outside_the_body(dir: &Path, what: &str) {
    for file in [
        "ground_truth/cloth.npz",
        "ground_truth/heldout/ground_truth/cloth.npz",
    ] {
        let worst = deepest_free_cloth_vertex(&dir.join(file));
        assert!(
            worst <= PENETRATION_TOLERANCE,
            "{file}: a {what} vertex {:.1} mm inside the body",
            worst * 1e3
        );
    }
}

/// Depth (m) of the deepest free (unpinned) cloth vertex inside the body over all frames of a
/// ground-truth `cloth.npz`, by the ray-parity inside test; 0 when none is inside.
fn deepest_free_cloth_vertex(path: &Path) -> f64 {
    let mut npz = NpzArchive::open(path).unwrap();
    let body = frames(&mut npz, "body_positions");
    let body_faces = faces(&mut npz, "body_faces");
    let cloth = frames(&mut npz, "cloth_positions");
    let pinned: Vec<i64> = npz.i64("pinned").unwrap().iter().copied().collect();
    assert!(!pinned.is_empty());
    let mut worst = 0.0f64;
    for t in 0..cloth.len() {
        for (v, p) in cloth[t].iter().enumerate() {
            if !pinned.contains(&(v as i64)) && inside(p.as_dvec3(), &body[t], &body_faces) {
                worst = worst.max(distance_to_mesh(p.as_dvec3(), &body[t], &body_faces));
            }
        }
    }
    worst
}

#[test]
fn bad_top_settings_give_errors_naming_the_key() {
    for (set, key) in [
        (
            "garment.top_below_armpits=-0.01",
            "garment.top_below_armpits",
        ),
        ("garment.top_below_armpits=0.9", "garment.top_below_armpits"),
        ("garment.hem_below_hips=-0.1", "garment.hem_below_hips"),
        ("garment.hem_below_hips=0.7", "garment.hem_below_hips"),
        ("garment.top_flare=-0.01", "garment.top_flare"),
        ("garment.top_flare=0.5", "garment.top_flare"),
        ("garment.clearance=-0.001", "garment.clearance"),
    ] {
        let e = config_error(&["garment.kind=\"top\"", set]);
        assert!(e.contains(key) && e.contains(TINY), "--set {set}: {e}");
    }
    // In range but crossed: a top edge below the hem is refused with both heights.
    let model = BodyModel::load_npz("assets/body/makehuman-test.npz").unwrap();
    let cfg = tiny_config(&[
        "garment.kind=\"top\"",
        "garment.top_below_armpits=0.5",
        "garment.hem_below_hips=0.0",
    ])
    .garment;
    let e = pica::synth::capture::top::sleeveless_top(&model, &cfg)
        .unwrap_err()
        .to_string();
    assert!(e.contains("sleeveless top") && e.contains("hem"), "{e}");
}

/// The generator's own penetration figures of a capture wearing the top are within the
/// file's tolerance: no free vertex deeper than it, at most 2 % of body vertices through it.
fn check_top_penetration_figures(report: &SynthReport) {
    for s in [&report.train, &report.heldout] {
        assert!(
            s.penetration.max_cloth_depth <= PENETRATION_TOLERANCE
                && s.penetration.mean_body_vertex_fraction <= 0.02,
            "{}: {:?}",
            s.motion,
            s.penetration
        );
    }
}

#[test]
fn simulated_top_stays_outside_the_decimated_demo_body_through_the_arm_swing() {
    // The demo body (5k faces, A-pose hands beside the hips) and the demo's finer top, on
    // 30 training frames (the training motion's arm swing): the regression case for a hem
    // that reaches the hands.
    let dir = scratch("demo-top");
    let report = generate(
        &tiny_config(&[
            "garment.kind=\"top\"",
            "subject.body=\"assets/body/makehuman-demo.npz\"",
            "subject.body_faces=5000",
            "garment.segments=48",
            "garment.rows=14",
            "motion.train_frames=30",
        ]),
        &dir,
        false,
    )
    .unwrap();
    check_top_penetration_figures(&report);
    let worst = deepest_free_cloth_vertex(&dir.join("ground_truth/cloth.npz"));
    assert!(
        worst <= PENETRATION_TOLERANCE,
        "a top vertex {:.1} mm inside the demo body",
        worst * 1e3
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// `shift` added to every frame's root translation of `seq`, saved as a pica motion file at `fps`.
fn shifted_motion_file(
    seq: &pica::body::BodySequence,
    shift: [f32; 3],
    fps: f64,
    path: &Path,
) -> pica::body::BodySequence {
    let mut transl = seq.transl().clone();
    for mut row in transl.rows_mut() {
        for c in 0..3 {
            row[c] += shift[c];
        }
    }
    let out = pica::body::BodySequence::new(
        path,
        Some(fps),
        seq.betas().to_vec(),
        seq.global_orient().clone(),
        seq.joint_pose().clone(),
        seq.expression().clone(),
        transl,
    )
    .unwrap();
    out.save_npz(path).unwrap();
    out
}

#[test]
fn a_motion_file_drives_the_capture_from_its_first_frame_over_the_origin() {
    let (tiny_dir, _) = tiny();
    let model = BodyModel::load_npz(tiny_dir.join("body_model.npz")).unwrap();
    let spec = pica::synth::motion::MotionSpec {
        kind: pica::synth::motion::MotionKind::Arms,
        frames: 10,
        fps: 30.0,
        amplitude: 1.0,
        speed: 1.0,
        ease_frames: 3,
        in_place: true,
    };
    let arms = pica::synth::motion::generate(&model, &spec).unwrap();
    let dir = scratch("motion-file");
    std::fs::create_dir_all(&dir).unwrap();
    // Start it mid-swing (frame 4 on) and 0.7 m to the side.
    let mid = pica::body::BodySequence::new(
        "mid",
        Some(30.0),
        arms.betas().to_vec(),
        arms.global_orient().slice(ndarray::s![4.., ..]).to_owned(),
        arms.joint_pose().slice(ndarray::s![4.., .., ..]).to_owned(),
        arms.expression().slice(ndarray::s![4.., ..]).to_owned(),
        arms.transl().slice(ndarray::s![4.., ..]).to_owned(),
    )
    .unwrap();
    let file = dir.join("arms.npz");
    let shifted = shifted_motion_file(&mid, [0.7, 0.0, -0.3], 30.0, &file);
    let file_s = file.display().to_string();
    let out = dir.join("capture");
    let config = tiny_config(&[
        &format!("motion.train=\"{file_s}\""),
        "motion.train_frames=5",
    ]);
    let report = generate(&config, &out, false).unwrap();
    assert_eq!(report.train.motion, file_s);
    assert_eq!(report.train.frames, 5);
    // The written body is the file's first frames, moved so the first stands over the origin:
    // the lead-in from the rest pose is simulated but not written.
    let seq =
        pica::cloth::eval::EvalSequence::load_npz(out.join("ground_truth/cloth.npz")).unwrap();
    assert_eq!(seq.frame_count(), 5);
    let body = seq.body.as_ref().unwrap();
    let t0 = shifted.transl().row(0).to_owned();
    let expected = shifted_motion_file(&shifted, [-t0[0], 0.0, -t0[2]], 30.0, &dir.join("e.npz"));
    #[allow(deprecated)]
    let device = burn::tensor::Device::ndarray();
    for t in 0..5 {
        let posed = pica::body::posed_mesh(&model, &expected.frame(t).unwrap(), &device).unwrap();
        for (p, q) in posed.positions.iter().zip(&body.frames[t]) {
            assert!((*p - q.as_vec3()).length() < 1e-4, "frame {t}: {p} vs {q}");
        }
    }
    // The garment came through the lead-in draped, not exploded or inside the body.
    assert!(seq.cloth.iter().flatten().all(|p| p.is_finite()));
    assert!(
        report.train.penetration.mean_cloth_vertex_fraction < 0.02,
        "{:?}",
        report.train.penetration
    );

    // A file at another frame rate, too few frames, and a name that is neither: clear errors.
    let slow = dir.join("slow.npz");
    shifted_motion_file(&mid, [0.0; 3], 25.0, &slow);
    let slow_s = slow.display().to_string();
    let e = generate(
        &tiny_config(&[
            &format!("motion.train=\"{slow_s}\""),
            "motion.train_frames=5",
        ]),
        &dir.join("c2"),
        false,
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("slow.npz") && e.contains("motion.fps") && e.contains("25"),
        "{e}"
    );
    let e = generate(
        &tiny_config(&[
            &format!("motion.heldout=\"{file_s}\""),
            "motion.heldout_frames=9",
        ]),
        &dir.join("c3"),
        false,
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("arms.npz") && e.contains("9 frames") && e.contains("has 6"),
        "{e}"
    );
    let e = config_error(&["motion.train=\"sideways\""]);
    assert!(e.contains("motion.train") && e.contains(".npz"), "{e}");
}
