//! `pica animate` and `pica eval --cloth` (issue #15) on a run trained for two iterations on the
//! tiny capture: LBS clothing reproduces `render_pose` pixel for pixel; a physics driver starts
//! from the LBS pose of the first frame and keeps the waistband on its LBS pose; the GIF, PLY,
//! OBJ and sequence outputs read back; bad inputs give one clear error.

use image::AnimationDecoder;
use pica::animate::output::{orbit_camera, write_gif};
use pica::animate::{ClothDrive, ClothMode, PinRule, animate, waistband};
use pica::cloth::sequence::ClothSequence;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("pica-animate-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// The tiny capture and a double-layer and a single-layer run trained on it (2 iterations).
fn runs() -> &'static (PathBuf, PathBuf, PathBuf) {
    static RUNS: OnceLock<(PathBuf, PathBuf, PathBuf)> = OnceLock::new();
    RUNS.get_or_init(|| {
        let dir = tmp("runs");
        let capture = dir.join("capture");
        crate::common::generate_tiny_capture(&capture);
        let train = |name: &str, extra: &[&str]| {
            let run = dir.join(name);
            crate::common::train_tiny_run(&capture, &run, extra);
            run
        };
        let double = train("double", &[]);
        let single = train("single", &["data.clothing=\"none\""]);
        (capture, double, single)
    })
}

/// A run loaded back with its capture's body model.
fn load(run: &Path) -> (pica::train::run::LoadedRun, pica::body::BodyModel) {
    let loaded = pica::train::run::load_run(run, None).unwrap();
    let body = pica::body::BodyModel::load_npz(pica::train::data::body_model_path(
        &loaded.capture,
        &loaded.config.data,
    ))
    .unwrap();
    (loaded, body)
}

fn pica(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_pica"))
        .args(args)
        .output()
        .expect("pica runs")
}

fn ok(args: &[&str]) {
    let out = pica(args);
    assert!(
        out.status.success(),
        "pica {}: {}",
        args.join(" "),
        String::from_utf8_lossy(&out.stderr)
    );
}

fn s(p: &Path) -> String {
    p.display().to_string()
}

fn png(path: &Path) -> image::RgbImage {
    image::open(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .to_rgb8()
}

#[test]
fn lbs_animation_renders_what_render_pose_renders_and_every_output_reads_back() {
    let (_, run, _) = runs();
    let out = tmp("lbs");
    ok(&[
        "animate",
        &s(run),
        "--motion",
        "walk",
        "--frames",
        "3",
        "--cloth",
        "lbs",
        "--ply",
        "--obj",
        "--out",
        &s(&out),
    ]);
    let (loaded, body) = load(run);
    let poses = pica::synth::motion::generate(
        &body,
        &pica::synth::motion::MotionSpec::new(pica::synth::motion::MotionKind::Walk, 3),
    )
    .unwrap()
    .frames();
    let camera = loaded.capture.cameras()[0].camera;
    for (t, pose) in poses.iter().enumerate() {
        let r = loaded
            .avatar
            .render_pose(pose, &camera, loaded.config.data.background)
            .unwrap();
        let expected =
            pica::animate::output::rgb8(&pica::train::eval::tensor_image(r.rgb).unwrap()).unwrap();
        let got = png(&out.join(format!("frames/{t:04}.png")));
        assert_eq!(got, expected, "frame {t} differs from render_pose");
    }
    // The GIF: 3 frames of the camera's size, 33 ms apart (30 fps, GIF's 10 ms ticks).
    let gif = image::codecs::gif::GifDecoder::new(std::io::BufReader::new(
        std::fs::File::open(out.join("animation.gif")).unwrap(),
    ))
    .unwrap();
    let frames = gif.into_frames().collect_frames().unwrap();
    assert_eq!(frames.len(), 3);
    for f in &frames {
        assert_eq!(
            f.buffer().dimensions(),
            (camera.width, camera.height),
            "GIF frame size"
        );
        let (num, den) = f.delay().numer_denom_ms();
        let ms = num as f64 / den as f64;
        assert!((ms - 30.0).abs() <= 10.0, "delay {ms} ms");
    }
    // PLY: every Gaussian of both layers, read back by pica's reader.
    let cloud = pica::export::read_gaussian_ply(out.join("ply/0002.ply")).unwrap();
    assert_eq!(cloud.len(), loaded.avatar.gaussian_count());
    // OBJ and sequence: the LBS-posed meshes.
    let posed = loaded.avatar.posed_meshes_for(&poses[2]).unwrap();
    let (cloth_obj, _) =
        pica::cloth::sequence::read_obj(&out.join("obj/clothing_0002.obj")).unwrap();
    let lbs_cloth = posed.clothing.unwrap();
    assert_eq!(cloth_obj.len(), lbs_cloth.vertex_count());
    for (a, b) in cloth_obj.iter().zip(&lbs_cloth.positions) {
        assert!((a.as_vec3() - *b).length() < 1e-5, "{a} vs {b}");
    }
    assert!(out.join("obj/body_0000.obj").exists());
    let seq = ClothSequence::load_npz(&out.join("sequence.npz")).unwrap();
    assert_eq!(seq.frames.len(), 3);
    assert_eq!(seq.body.as_ref().unwrap().frames.len(), 3);
    // A capture's smpl_params.npz (here its held-out motion) is read as the capture reader
    // reads it for training and evaluation: the body of `pica eval`'s novel poses.
    let (capture, _, _) = runs();
    let held_dir = capture.join("ground_truth/heldout");
    let held_out = tmp("lbs-heldout");
    ok(&[
        "animate",
        &s(run),
        "--motion",
        &s(&held_dir.join("smpl_params.npz")),
        "--frames",
        "2",
        "--cloth",
        "lbs",
        "--no-gif",
        "--out",
        &s(&held_out),
    ]);
    let held = pica::capture::Capture::open(&held_dir, &Default::default()).unwrap();
    let held_seq = pica::train::data::fit_sequence(held.body().unwrap(), &body).unwrap();
    let expected = loaded
        .avatar
        .posed_meshes_for(&held_seq.frame(1).unwrap())
        .unwrap()
        .body;
    let got = ClothSequence::load_npz(&held_out.join("sequence.npz")).unwrap();
    let got_body = &got.body.as_ref().unwrap().frames[1];
    for (a, b) in got_body.iter().zip(&expected.positions) {
        assert!(
            (a.as_vec3() - *b).length() < 1e-5,
            "held-out body {a} vs {b}"
        );
    }
    let timings: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("timings.json")).unwrap()).unwrap();
    for key in [
        "lbs_seconds",
        "cloth_seconds",
        "render_seconds",
        "animation_fps",
    ] {
        assert!(timings[key].as_f64().unwrap() >= 0.0, "{key}");
    }
}

#[test]
fn physics_drivers_start_from_the_lbs_pose_and_keep_the_waistband_on_it() {
    let (_, run, _) = runs();
    let (loaded, body) = load(run);
    let poses = pica::synth::motion::generate(
        &body,
        &pica::synth::motion::MotionSpec::new(pica::synth::motion::MotionKind::Twist, 4),
    )
    .unwrap()
    .frames();
    let lbs: Vec<_> = poses
        .iter()
        .map(|p| {
            loaded
                .avatar
                .posed_meshes_for(p)
                .unwrap()
                .clothing
                .unwrap()
                .positions
        })
        .collect();
    let canonical =
        pica::geometry::tensor_points(loaded.avatar.clothing.as_ref().unwrap().vertices.val())
            .unwrap();
    let faces = loaded.avatar.clothing.as_ref().unwrap().faces();
    let (pins, _) = waistband(&canonical, faces, 0.01);
    assert!(!pins.is_empty() && pins.len() < canonical.len());
    // The top-loop rule (the default height band is the same driver path with other pins).
    let drive = ClothDrive {
        mode: ClothMode::Solver,
        settle_frames: 0,
        pin_rule: PinRule::TopLoop,
        ..ClothDrive::lbs()
    };
    let mut seen = Vec::new();
    let a = animate(&loaded.avatar, &poses, &drive, |t, _| seen.push(t)).unwrap();
    assert_eq!(seen, vec![0, 1, 2, 3]);
    assert_eq!(a.pinned, pins);
    // PICA's G_0: frame 0 is the LBS pose of the first frame, as it is.
    assert_eq!(a.frames[0].clothing.as_ref().unwrap(), &lbs[0]);
    for (t, (frame, lbs_t)) in a.frames.iter().zip(&lbs).enumerate().skip(1) {
        let c = frame.clothing.as_ref().unwrap();
        assert!(frame.report.is_some(), "frame {t} has its solver report");
        for &v in &pins {
            assert!(
                (c[v] - lbs_t[v]).length() < 1e-5,
                "frame {t}: pinned vertex {v} off its LBS pose"
            );
        }
        // The free cloth moves under physics: not the LBS pose.
        let off = c
            .iter()
            .zip(lbs_t)
            .map(|(p, q)| (*p - *q).length())
            .fold(0.0f32, f32::max);
        assert!(off > 1e-4, "frame {t}: the solver's clothing equals LBS");
    }
    // The GNN driver (the shipped model) advances the same garment with finite positions.
    let gnn = pica::cloth::gnn::checkpoint::load_model(
        &crate::common::root().join("assets/cloth/gnn-cpu.bpk"),
        None,
        &pica::backend::device(pica::config::BackendKind::Ndarray).unwrap(),
    )
    .unwrap();
    let drive = ClothDrive {
        mode: ClothMode::Gnn,
        gnn: Some(gnn),
        settle_frames: 1,
        ..ClothDrive::lbs()
    };
    let a = animate(&loaded.avatar, &poses[..3], &drive, |_, _| {}).unwrap();
    assert_eq!(a.start.len(), 2, "the warm start and one settling step");
    assert!(
        a.frames
            .iter()
            .all(|f| f.clothing.as_ref().unwrap().iter().all(|p| p.is_finite()))
    );
}

#[test]
fn eval_scores_the_held_out_motion_per_cloth_driver() {
    let (_, run, _) = runs();
    let out = tmp("eval");
    ok(&[
        "eval",
        &s(run),
        "--no-lpips",
        "--images",
        "1",
        "--cloth",
        "solver",
        "--settle-frames",
        "1",
        "--out",
        &s(&out),
    ]);
    let r: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("eval.json")).unwrap()).unwrap();
    let drivers = r["novel_pose_cloth"].as_array().unwrap();
    assert_eq!(drivers.len(), 2);
    assert_eq!(drivers[0]["driver"], "lbs");
    assert_eq!(drivers[1]["driver"], "solver");
    // The LBS row is the novel-pose set itself.
    assert_eq!(drivers[0]["summary"]["mean"], r["novel_pose"]["mean"]);
    for d in drivers {
        let dist = &d["cloth_distance"];
        let (mean, p95) = (
            dist["mean"].as_f64().unwrap(),
            dist["p95"].as_f64().unwrap(),
        );
        assert!(mean > 0.0 && mean < 0.5 && p95 >= mean, "{d}");
        assert!(!d["summary"]["views"].as_array().unwrap().is_empty());
    }
    assert!(out.join("novel_pose_solver").is_dir());
    let md = std::fs::read_to_string(out.join("eval.md")).unwrap();
    assert!(md.contains("| solver |"), "{md}");
}

#[test]
fn bad_animation_inputs_give_one_clear_error() {
    let (capture, double, single) = runs();
    let out = tmp("bad");
    let motion_file = capture.join("smpl_params.npz");
    let motion = s(&motion_file);
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["--motion", "moonwalk", "--frames", "2"], "moonwalk"),
        (vec!["--motion", "walk", "--frames", "0"], "--frames 0"),
        (
            vec!["--motion", &motion, "--frames", "100000"],
            "--frames 100000",
        ),
        (
            vec!["--motion", "walk", "--frames", "2", "--cloth", "cape"],
            "cape",
        ),
        (
            vec!["--motion", "walk", "--frames", "2", "--camera", "NoSuchCam"],
            "NoSuchCam",
        ),
        (
            vec!["--motion", "walk", "--frames", "2", "--size", "0x5"],
            "--size",
        ),
        (
            vec!["--motion", "walk", "--frames", "2", "--material", "1,2"],
            "--material",
        ),
        (
            vec![
                "--motion",
                "walk",
                "--frames",
                "2",
                "--set",
                "train.iterations=3",
            ],
            "only solver",
        ),
        (
            vec![
                "--motion",
                "walk",
                "--frames",
                "2",
                "--set",
                "solver.nosuch=3",
            ],
            "nosuch",
        ),
    ];
    for (extra, needle) in cases {
        let mut args = vec!["animate".to_string(), s(double), "--out".into(), s(&out)];
        args.extend(extra.iter().map(|a| a.to_string()));
        let argv: Vec<&str> = args.iter().map(String::as_str).collect();
        let r = pica(&argv);
        let err = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(1), "{argv:?}: {err}");
        assert!(
            err.contains(needle),
            "{argv:?}: the error does not name {needle}: {err}"
        );
        assert!(!err.contains("panicked"), "{err}");
    }
    let r = pica(&[
        "animate",
        &s(single),
        "--motion",
        "walk",
        "--frames",
        "2",
        "--cloth",
        "solver",
        "--out",
        &s(&out),
    ]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(1), "{err}");
    assert!(err.contains("clothing layer"), "{err}");
}

#[test]
fn gif_frames_round_trip_and_the_orbit_camera_looks_at_its_target() {
    let dir = tmp("gif");
    std::fs::create_dir_all(&dir).unwrap();
    let frames: Vec<image::RgbImage> = (0..4u8)
        .map(|k| {
            image::RgbImage::from_fn(8, 6, |x, y| {
                image::Rgb([60 * k, 20 * x as u8, 30 * y as u8])
            })
        })
        .collect();
    let path = dir.join("a.gif");
    write_gif(&path, &frames, 25.0).unwrap();
    let back = image::codecs::gif::GifDecoder::new(std::io::BufReader::new(
        std::fs::File::open(&path).unwrap(),
    ))
    .unwrap()
    .into_frames()
    .collect_frames()
    .unwrap();
    assert_eq!(back.len(), 4);
    for (f, src) in back.iter().zip(&frames) {
        let (num, den) = f.delay().numer_denom_ms();
        assert!((num as f64 / den as f64 - 40.0).abs() < 1e-9);
        // A 4-colour-per-row image quantises to nearly itself.
        let err = f
            .buffer()
            .pixels()
            .zip(src.pixels())
            .map(|(a, b)| {
                (0..3)
                    .map(|c| (a.0[c] as i32 - b.0[c] as i32).abs())
                    .max()
                    .unwrap()
            })
            .max()
            .unwrap();
        assert!(err <= 24, "quantisation error {err}");
    }
    assert!(write_gif(&path, &[], 30.0).is_err());
    assert!(write_gif(&path, &frames, 0.0).is_err());
    let mixed = vec![frames[0].clone(), image::RgbImage::new(3, 3)];
    assert!(write_gif(&path, &mixed, 30.0).is_err());

    let target = glam::Vec3::new(0.1, 0.9, -0.2);
    for k in 0..6 {
        let angle = k as f32;
        let cam = orbit_camera(target, 2.0, 0.3, angle, 0.8, 64, 48).unwrap();
        let p = cam.project(target).unwrap();
        assert!(
            (p.x - 32.0).abs() < 1e-3 && (p.y - 24.0).abs() < 1e-3,
            "{p}"
        );
        let c = cam.center();
        let horizontal = glam::Vec2::new(c.x - target.x, c.z - target.z).length();
        assert!((horizontal - 2.0).abs() < 1e-4 && (c.y - target.y - 0.3).abs() < 1e-5);
    }
    assert!(orbit_camera(target, 0.0, 0.0, 0.0, 0.8, 64, 48).is_err());
}
