//! End-to-end stage-1 training on the tiny synthetic capture: the loss falls, PSNR rises,
//! checkpoints resume exactly, evaluation writes its tables, bad configs and run folders give
//! clear errors.

use crate::common;

use crate::common::root;
use pica::train::config::TrainConfig;
use pica::train::{Trainer, checkpoint};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("pica-train-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// The tiny synthetic capture, generated once per test binary.
fn capture() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = tmp("capture");
        common::generate_tiny_capture(&dir);
        dir
    })
}

/// Trains a fresh run with `overrides` to its end, loads it back and evaluates it every 4th
/// frame (LPIPS as asked).
fn train_load_evaluate(
    name: &str,
    overrides: &[&str],
    lpips: bool,
) -> (
    PathBuf,
    pica::train::run::LoadedRun,
    pica::train::run::RunEvaluation,
) {
    let run = tmp(name);
    let mut t = Trainer::new(config(overrides), capture(), &run, false).unwrap();
    t.run(false).unwrap();
    drop(t);
    let loaded = pica::train::run::load_run(&run, None).unwrap();
    let r = pica::train::run::evaluate_run(
        &run,
        &loaded,
        &pica::train::run::EvalOptions {
            frame_step: Some(4),
            lpips: Some(lpips),
            ..Default::default()
        },
    )
    .unwrap();
    (run, loaded, r)
}

fn config(overrides: &[&str]) -> TrainConfig {
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    pica::config::load_config(&root().join("configs/test.toml"), &o).unwrap()
}

#[test]
fn training_lowers_the_loss_and_raises_psnr() {
    let run = tmp("learn");
    let cfg = config(&[
        "train.iterations=60",
        "train.eval_every=0",
        "train.checkpoint_every=0",
    ]);
    let mut t = Trainer::new(cfg, capture(), &run, false).unwrap();
    let views = t.periodic_views(3);
    let before = t.evaluate(&views, None).unwrap();
    let mut first = Vec::new();
    let mut last = Vec::new();
    for i in 0..60 {
        let s = t.step().unwrap();
        assert!(s.total.is_finite());
        if i < 10 {
            first.push(s.terms[0].1);
        }
        if i >= 50 {
            last.push(s.terms[0].1);
        }
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    assert!(
        mean(&last) < 0.7 * mean(&first),
        "training mse {:.5} → {:.5}",
        mean(&first),
        mean(&last)
    );
    let after = t.evaluate(&views, None).unwrap();
    assert!(
        after.mean.psnr > before.mean.psnr + 1.0,
        "held-out PSNR {:.2} → {:.2}",
        before.mean.psnr,
        after.mean.psnr
    );
    let _ = std::fs::remove_dir_all(&run);
}

/// `loss.strain` pulls the posed clothing's edges towards their canonical rest lengths: with a
/// negligible weight (1e-9, so the term is logged but moves nothing) against a strong one, from
/// the same seed and so the same samples, the strong run ends with less than half the strain.
#[test]
fn the_strain_term_keeps_the_posed_clothing_at_its_rest_lengths() {
    let strain_of = |weight: &str| -> Vec<f64> {
        let run = tmp(&format!("strain-{weight}"));
        let cfg = config(&[
            "train.iterations=40",
            "train.checkpoint_every=0",
            // Learning rates at which 40 steps can move the clothing by centimetres.
            "lr.deformer=1e-2",
            "lr.skinning=1e-2",
            &format!("loss.strain={weight}"),
        ]);
        let mut t = Trainer::new(cfg, capture(), &run, false).unwrap();
        let values: Vec<f64> = (0..40)
            .map(|_| {
                let s = t.step().unwrap();
                s.terms
                    .iter()
                    .find(|(k, _)| *k == "strain")
                    .expect("strain term")
                    .1
            })
            .collect();
        let _ = std::fs::remove_dir_all(&run);
        values
    };
    let (free, held) = (strain_of("1e-9"), strain_of("300.0"));
    assert!(free[0] > 0.0 && (free[0] - held[0]).abs() <= 1e-9 * free[0].max(1e-12));
    let tail = |v: &[f64]| v[30..].iter().sum::<f64>() / 10.0;
    eprintln!(
        "strain, last 10 steps: {:.3e} held, {:.3e} free",
        tail(&held),
        tail(&free)
    );
    assert!(
        tail(&held) < 0.5 * tail(&free),
        "strain over the last 10 steps: {:.3e} with the term against {:.3e} without",
        tail(&held),
        tail(&free)
    );
}

#[test]
fn resume_continues_exactly() {
    let straight = tmp("straight");
    let split = tmp("split");
    let base = [
        "train.iterations=8",
        "train.eval_every=0",
        "train.snapshot_every=0",
    ];
    let mut a = Trainer::new(config(&base), capture(), &straight, false).unwrap();
    let mut losses_a = Vec::new();
    for _ in 0..8 {
        losses_a.push(a.step().unwrap().total);
    }
    let mut b = Trainer::new(config(&base), capture(), &split, false).unwrap();
    let mut losses_b = Vec::new();
    for _ in 0..4 {
        losses_b.push(b.step().unwrap().total);
    }
    b.checkpoint().unwrap();
    drop(b);
    // A fresh run into a folder with a checkpoint is refused (never overwrite a checkpoint).
    let err = Trainer::new(config(&base), capture(), &split, false)
        .err()
        .unwrap()
        .to_string();
    assert!(err.contains("--resume"), "{err}");
    let mut c = Trainer::new(config(&base), capture(), &split, true).unwrap();
    assert_eq!(c.state.iteration, 4);
    for _ in 0..4 {
        losses_b.push(c.step().unwrap().total);
    }
    for (i, (x, y)) in losses_a.iter().zip(&losses_b).enumerate() {
        assert!(
            (x - y).abs() <= 1e-5 * x.abs().max(1e-3),
            "iteration {i}: {x} vs {y}"
        );
    }
    let _ = std::fs::remove_dir_all(&straight);
    let _ = std::fs::remove_dir_all(&split);
}

#[test]
fn run_loop_writes_logs_checkpoints_and_evaluation() {
    let (run, loaded, r) = train_load_evaluate(
        "loop",
        &[
            "train.iterations=6",
            "train.log_every=2",
            "train.eval_every=3",
            "train.snapshot_every=3",
            "train.checkpoint_every=3",
            "train.keep_checkpoints=1",
        ],
        true,
    );
    let ckpt = checkpoint::latest(&run).unwrap().unwrap();
    assert!(ckpt.ends_with("it-0000006"));
    assert!(!run.join("checkpoints/it-0000003").exists());
    let log = std::fs::read_to_string(run.join("metrics.jsonl")).unwrap();
    // Iterations 0, 2, 4 and the last one (5).
    assert_eq!(log.lines().count(), 4, "{log}");
    assert!(run.join("snapshots/it-0000006.png").exists());
    assert!(run.join("config.resolved.toml").exists());
    assert!(r.novel_view.mean.psnr.is_finite() && r.novel_view.mean.psnr > 5.0);
    assert!(r.novel_view.mean.lpips.is_some_and(|l| l.is_finite()));
    assert!(
        r.novel_pose.is_some(),
        "the tiny capture has a held-out motion"
    );
    for f in ["eval/eval.json", "eval/eval.md"] {
        assert!(run.join(f).exists(), "{f}");
    }
    // eval.json reads back as the evaluation (pica ablate reuses a finished variant's scores).
    let back: pica::train::run::RunEvaluation =
        serde_json::from_slice(&std::fs::read(run.join("eval/eval.json")).unwrap()).unwrap();
    assert_eq!(back.novel_view.mean.psnr, r.novel_view.mean.psnr);
    assert_eq!(back.novel_view.views.len(), r.novel_view.views.len());
    assert_eq!(back.iterations, r.iterations);
    // The side-by-side PNGs carry a fourth panel, the label comparison (the capture has cloth
    // masks): ground truth | render | error | label.
    let png = std::fs::read_dir(run.join("eval/novel_view"))
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path();
    let (w, h) = image::image_dimensions(&png).unwrap();
    let cam = &loaded.capture.cameras()[0].camera;
    assert_eq!((w, h), (4 * cam.width, cam.height), "{}", png.display());
    let html = pica::train::report::write_report(&run, Some(&r), "").unwrap();
    let text = std::fs::read_to_string(html).unwrap();
    assert!(text.contains("PSNR") && text.contains("loss.png"));
    let _ = std::fs::remove_dir_all(&run);
}

#[test]
fn bad_configs_name_the_key() {
    let bad = |set: &str| {
        pica::config::load_config::<TrainConfig>(
            &root().join("configs/test.toml"),
            &[set.to_string()],
        )
        .unwrap_err()
        .to_string()
    };
    let e = bad("train.iterations=0");
    assert!(
        e.contains("train.iterations") && e.contains("test.toml"),
        "{e}"
    );
    let e = bad("lr.color=-1");
    assert!(e.contains("lr.color"), "{e}");
    let e = bad("loss.ssimm=1");
    assert!(e.contains("ssimm"), "{e}");
    let e = bad("data.frames=\"5:2\"");
    assert!(e.contains("data.frames"), "{e}");
}

#[test]
fn missing_capture_files_are_named() {
    let dir = tmp("nobody");
    // A capture without body parameters cannot drive an avatar.
    let src = capture();
    std::fs::create_dir_all(&dir).unwrap();
    for entry in [
        "calibration.csv",
        "rgbs",
        "masks",
        "cloth_masks",
        "body_model.npz",
        "garment_template.obj",
    ] {
        let from = src.join(entry);
        let status = std::process::Command::new("cp")
            .arg("-r")
            .arg(&from)
            .arg(dir.join(entry))
            .status()
            .unwrap();
        assert!(status.success());
    }
    let err = Trainer::new(config(&[]), &dir, &dir.join("run"), false)
        .err()
        .unwrap()
        .to_string();
    assert!(err.contains("smpl_params.npz"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn cli_demo_quick_then_eval_with_the_actorshq_protocol() {
    let out = tmp("demo");
    let pica = env!("CARGO_BIN_EXE_pica");
    let run = |args: &[&str]| {
        let o = std::process::Command::new(pica)
            .args(args)
            .current_dir(std::env::temp_dir())
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "pica {args:?}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        String::from_utf8_lossy(&o.stdout).to_string()
    };
    let out_s = out.to_str().unwrap();
    let table = run(&["demo", "--quick", "--out", out_s]);
    assert!(
        table.contains("novel view") && table.contains("novel pose"),
        "{table}"
    );
    for f in [
        "report.html",
        "run/report/index.html",
        "run/eval/eval.json",
        "capture/synth.json",
    ] {
        assert!(out.join(f).exists(), "{f}");
    }
    // The held-out motion with all three cloth drivers: scored, a GIF of every motion frame and
    // a PLY of the middle one each, both embedded in / next to the report.
    let eval: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("run/eval/eval.json")).unwrap()).unwrap();
    let drivers: Vec<&str> = eval["novel_pose_cloth"]
        .as_array()
        .unwrap()
        .iter()
        .map(|d| d["driver"].as_str().unwrap())
        .collect();
    assert_eq!(drivers, ["lbs", "solver", "gnn"]);
    let gaussians = eval["gaussians"].as_u64().unwrap() as usize;
    let index = std::fs::read_to_string(out.join("run/report/index.html")).unwrap();
    let mut frame_counts = Vec::new();
    for sub in ["novel_pose", "novel_pose_solver", "novel_pose_gnn"] {
        let dir = out.join("run/eval").join(sub);
        let gif = image::codecs::gif::GifDecoder::new(std::io::BufReader::new(
            std::fs::File::open(dir.join("motion.gif")).unwrap(),
        ))
        .unwrap();
        use image::AnimationDecoder;
        let frames = gif.into_frames().collect_frames().unwrap();
        assert!(frames.len() > 1, "{sub}: {} GIF frames", frames.len());
        frame_counts.push(frames.len());
        let ply: Vec<PathBuf> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|e| e == "ply"))
            .collect();
        assert_eq!(ply.len(), 1, "{sub}: one PLY frame");
        let cloud = pica::export::read_gaussian_ply(&ply[0]).unwrap();
        assert_eq!(cloud.len(), gaussians, "{sub}: every Gaussian in the PLY");
        assert!(
            index.contains(&format!("{sub}_motion.gif")),
            "{sub}: GIF in the report"
        );
        assert!(out.join(format!("run/report/{sub}_motion.gif")).exists());
    }
    assert!(
        frame_counts.windows(2).all(|w| w[0] == w[1]),
        "{frame_counts:?}"
    );
    // The try-on panel: the avatar wearing the shipped tiny top-wearer's garment through the
    // held-out motion (by the solver), its side-by-side and GIF next to the report.
    let tryon: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("tryon/tryon.json")).unwrap()).unwrap();
    assert_eq!(tryon["animation"]["cloth"], "solver");
    assert_eq!(
        tryon["animation"]["frames"].as_u64().unwrap() as usize,
        frame_counts[0]
    );
    let shipped = pica::avatar::file::load_avatar_file(
        &pica::io::resolve_asset(std::path::Path::new("assets/avatars/top-tiny.avatar.npz")),
        &pica::backend::device(pica::config::BackendKind::Ndarray).unwrap(),
    )
    .unwrap();
    let top = shipped.avatar.clothing.as_ref().unwrap().vertex_count();
    assert_eq!(
        tryon["fit"]["garment_vertices"].as_u64().unwrap() as usize,
        top
    );
    assert!(index.contains("Virtual try-on") && index.contains("tryon_animation.gif"));
    let sheet = image::open(out.join("run/report/tryon_side_by_side.png")).unwrap();
    assert_eq!((sheet.width(), sheet.height()), (3 * 256, 256));
    assert!(out.join("run/report/tryon_animation.gif").exists());
    // A second run reuses the capture and the finished training.
    let ckpt = checkpoint::latest(&out.join("run")).unwrap().unwrap();
    run(&["demo", "--quick", "--out", out_s]);
    assert_eq!(checkpoint::latest(&out.join("run")).unwrap().unwrap(), ckpt);
    let ahq = out.join("eval-ahq");
    let table = run(&[
        "eval",
        out.join("run").to_str().unwrap(),
        "--protocol",
        "actorshq",
        "--no-lpips",
        "--out",
        ahq.to_str().unwrap(),
    ]);
    assert!(table.contains("Actorshq"), "{table}");
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(ahq.join("eval.json")).unwrap()).unwrap();
    let psnr = json["novel_view"]["mean"]["psnr"].as_f64().unwrap();
    // Masked PSNR only counts the subject, so it is below the full-frame figure.
    let full: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("run/eval/eval.json")).unwrap()).unwrap();
    assert!(
        psnr < full["novel_view"]["mean"]["psnr"].as_f64().unwrap(),
        "{psnr}"
    );
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn the_time_budget_stops_with_a_checkpoint() {
    let run = tmp("budget");
    // A budget of ~0 minutes: the first iteration spends it.
    let cfg = config(&["train.iterations=50", "train.max_minutes=0.00001"]);
    let mut t = Trainer::new(cfg.clone(), capture(), &run, false).unwrap();
    t.run(false).unwrap();
    assert_eq!(t.state.iteration, 1);
    drop(t);
    let ckpt = checkpoint::latest(&run).unwrap().unwrap();
    assert!(ckpt.ends_with("it-0000001"));
    // Resuming a spent budget does no more work.
    let mut t = Trainer::new(cfg, capture(), &run, true).unwrap();
    t.run(false).unwrap();
    assert_eq!(t.state.iteration, 1);
    let _ = std::fs::remove_dir_all(&run);
}

#[test]
fn held_out_of_scores_the_cameras_every_nested_split_holds_out() {
    use pica::train::run::novel_view_cameras;
    let open = |views: usize| {
        let mut cfg = config(&[]);
        cfg.data.train_views = views;
        pica::train::data::open_capture(capture(), &cfg.data).unwrap()
    };
    let (two, four) = (open(2), open(4));
    // The even splits are nested: the 2-view training set is inside the 4-view one.
    assert!(
        two.split()
            .train
            .iter()
            .all(|c| four.split().train.contains(c))
    );
    // Both runs score the 4-view split's test cameras when held_out_of = 4.
    let shared = novel_view_cameras(&two, 4).unwrap();
    assert_eq!(shared, four.split().test);
    assert_eq!(novel_view_cameras(&four, 4).unwrap(), four.split().test);
    assert_eq!(novel_view_cameras(&two, 0).unwrap(), two.split().test);
    assert!(shared.len() < two.split().test.len());
    // A split of every camera leaves nothing to score: the error names the key.
    let n = two.cameras().len();
    let e = novel_view_cameras(&two, n).unwrap_err().to_string();
    assert!(e.contains("eval.held_out_of"), "{e}");
}

#[test]
fn label_comparison_marks_false_positives_and_negatives() {
    use ndarray::Array2;
    use pica::train::eval::{label_comparison_image, mask_iou};
    let label = Array2::from_shape_vec((1, 4), vec![0.9f32, 0.9, 0.1, 0.1]).unwrap();
    let cloth = Array2::from_shape_vec((1, 4), vec![1.0f32, 0.0, 1.0, 0.0]).unwrap();
    let img = label_comparison_image(&label, &cloth);
    let px = |x: usize| [0, 1, 2].map(|k| img[[0, x, k]]);
    assert_eq!(px(0), [1.0, 1.0, 1.0], "both");
    assert_eq!(px(1), [1.0, 0.0, 0.0], "label only");
    assert_eq!(px(2), [0.0, 0.3, 1.0], "mask only");
    assert_eq!(px(3), [0.0, 0.0, 0.0], "neither");
    assert!((mask_iou(&label, &cloth) - 1.0 / 3.0).abs() < 1e-12);
}

#[test]
fn a_single_layer_run_scores_no_label_iou() {
    let (run, loaded, r) = train_load_evaluate(
        "single",
        &[
            "data.clothing=\"none\"",
            "train.iterations=2",
            "train.eval_every=0",
            "train.snapshot_every=0",
            "train.checkpoint_every=2",
        ],
        false,
    );
    assert!(!loaded.avatar.is_double_layer());
    assert!(r.novel_view.mean.psnr.is_finite());
    assert_eq!(
        r.novel_view.mean.label_iou, None,
        "no label channel to score"
    );
    assert!(r.novel_pose.is_some_and(|p| p.mean.label_iou.is_none()));
    let _ = std::fs::remove_dir_all(&run);
}

#[test]
fn an_image_that_breaks_mid_run_stops_with_a_checkpoint_and_resumes() {
    let cap = tmp("breaks");
    common::copy_dir(capture(), &cap);
    let run = tmp("breaks-run");
    let cfg = config(&["train.iterations=6", "train.checkpoint_every=100"]);
    // Every image is decoded when the trainer starts: a truncated one stops it there.
    let victim = cap.join("rgbs/Cam001/Cam001_rgb000002.png");
    let good = std::fs::read(&victim).unwrap();
    std::fs::write(&victim, &good[..good.len() / 2]).unwrap();
    let err = Trainer::new(cfg.clone(), &cap, &run, false)
        .err()
        .expect("a truncated training image stops the start")
        .to_string();
    assert!(err.contains("Cam001_rgb000002.png"), "{err}");
    assert!(checkpoint::latest(&run).unwrap().is_none());
    std::fs::write(&victim, &good).unwrap();

    // A file that goes bad after the start: the run writes a checkpoint and says so.
    let mut t = Trainer::new(cfg.clone(), &cap, &run, false).unwrap();
    t.step().unwrap();
    t.step().unwrap();
    let mut saved = Vec::new();
    for dir in ["rgbs", "masks"] {
        for cam in std::fs::read_dir(cap.join(dir)).unwrap() {
            for f in std::fs::read_dir(cam.unwrap().path()).unwrap() {
                let p = f.unwrap().path();
                let bytes = std::fs::read(&p).unwrap();
                std::fs::write(&p, &bytes[..bytes.len() / 2]).unwrap();
                saved.push((p, bytes));
            }
        }
    }
    let err = t
        .run(false)
        .expect_err("the damaged views stop the run")
        .to_string();
    assert!(err.contains(".png") && err.contains("--resume"), "{err}");
    drop(t);
    let ckpt = checkpoint::latest(&run)
        .unwrap()
        .expect("a checkpoint of the work done");
    assert!(ckpt.ends_with("it-0000002"), "{}", ckpt.display());
    for (p, bytes) in saved {
        std::fs::write(p, bytes).unwrap();
    }
    let mut t = Trainer::new(cfg, &cap, &run, true).unwrap();
    assert_eq!(t.state.iteration, 2);
    t.run(false).unwrap();
    assert_eq!(t.state.iteration, 6);
    let _ = std::fs::remove_dir_all(&run);
    let _ = std::fs::remove_dir_all(&cap);
}

#[test]
fn the_same_seed_gives_identical_captures_and_runs() {
    // Two synthetic captures from the same config: the same bytes in every file but the report
    // of wall times (synth.json).
    let a = tmp("det-capture-a");
    common::generate_tiny_capture(&a);
    let (ta, tb) = (common::all_files(&a), common::all_files(capture()));
    assert_eq!(
        ta.keys().collect::<Vec<_>>(),
        tb.keys().collect::<Vec<_>>(),
        "the same files"
    );
    for (path, bytes) in &ta {
        if path.file_name().is_some_and(|n| n == "synth.json") {
            continue;
        }
        assert!(
            bytes == &tb[path],
            "{} differs between two runs",
            path.display()
        );
    }
    let _ = std::fs::remove_dir_all(&a);

    // Two training runs from the same seed: bit-identical losses at every step and identical
    // rendered images at the end (the record files themselves differ: burn stores random
    // parameter ids in them).
    let cfg = config(&[
        "train.iterations=4",
        "train.eval_every=0",
        "train.snapshot_every=0",
    ]);
    let losses = |name: &str| {
        let run = tmp(name);
        let mut t = Trainer::new(cfg.clone(), capture(), &run, false).unwrap();
        let l: Vec<u64> = (0..4).map(|_| t.step().unwrap().total.to_bits()).collect();
        let eval = t.evaluate(&[(0, 0)], None).unwrap();
        drop(t);
        let _ = std::fs::remove_dir_all(&run);
        (l, eval.mean.psnr.to_bits())
    };
    assert_eq!(
        losses("det-run-a"),
        losses("det-run-b"),
        "two runs of one seed differ"
    );
}

/// `iteration → loss` of a run's metrics.jsonl (the losses as written, bit for bit).
fn logged_losses(run: &Path) -> std::collections::BTreeMap<u64, String> {
    let text = std::fs::read_to_string(run.join("metrics.jsonl")).unwrap();
    text.lines()
        .map(|l| {
            let v: serde_json::Value = serde_json::from_str(l).unwrap();
            (v["iteration"].as_u64().unwrap(), v["loss"].to_string())
        })
        .collect()
}

#[test]
fn a_sigkilled_train_resumes_to_the_uninterrupted_result() {
    let exe = env!("CARGO_BIN_EXE_pica");
    let args = |run: &Path| {
        let mut c = std::process::Command::new(exe);
        c.args(["train", "--config"])
            .arg(root().join("configs/test.toml"))
            .arg("--capture")
            .arg(capture())
            .arg("--out")
            .arg(run)
            .args([
                "--set",
                "train.iterations=30",
                "--set",
                "train.checkpoint_every=4",
            ])
            .args([
                "--set",
                "train.eval_every=0",
                "--set",
                "train.snapshot_every=0",
            ])
            .args(["--set", "train.log_every=1"])
            .current_dir(root())
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null());
        c
    };
    let straight = tmp("sigkill-straight");
    assert!(args(&straight).status().unwrap().success());

    let killed = tmp("sigkill-killed");
    // Wait for the first checkpoint, then kill the process between checkpoints.
    let (status, resumed_from) = common::sigkill_after_first_checkpoint(args(&killed), &killed);
    assert!(
        !status.success() || resumed_from == 30,
        "the run was killed before its end (checkpoint {resumed_from})"
    );
    let mut resume = std::process::Command::new(exe);
    resume
        .args(["train", "--out"])
        .arg(&killed)
        .arg("--resume")
        .current_dir(root())
        .stdout(std::process::Stdio::null());
    let out = resume.output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // The resumed run logged the same loss at every iteration as the uninterrupted one.
    let (a, b) = (logged_losses(&straight), logged_losses(&killed));
    assert_eq!(a.len(), 30);
    assert_eq!(a, b, "killed at iteration ≥ {resumed_from}, resumed");
    let lines = std::fs::read_to_string(killed.join("metrics.jsonl")).unwrap();
    assert_eq!(
        lines.lines().count(),
        30,
        "one record per iteration, none twice"
    );
    // ... and the final avatars hold the same parameters, bit for bit, in the same order (the
    // record files differ: burn stores random parameter ids in them).
    let (pa, pb) = (final_parameters(&straight), final_parameters(&killed));
    assert!(pa.len() > 10, "{} parameter tensors", pa.len());
    assert_eq!(pa.len(), pb.len());
    for (k, (a, b)) in pa.iter().zip(&pb).enumerate() {
        assert!(
            a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits()),
            "parameter tensor {k} ({} values) differs after the kill and resume",
            a.len()
        );
    }
    let _ = std::fs::remove_dir_all(&straight);
    let _ = std::fs::remove_dir_all(&killed);
}

/// Every float parameter of `run`'s final avatar, in the module's visiting order.
fn final_parameters(run: &Path) -> Vec<Vec<f32>> {
    use burn::module::{Module, ModuleVisitor, Param};
    struct Collect(Vec<Vec<f32>>);
    impl ModuleVisitor for Collect {
        fn visit_float<const D: usize>(&mut self, param: &Param<burn::tensor::Tensor<D>>) {
            self.0.push(
                param
                    .val()
                    .into_data()
                    .convert::<f32>()
                    .try_to_vec::<f32>()
                    .unwrap(),
            );
        }
    }
    let loaded = pica::train::run::load_run(run, Some(capture())).unwrap();
    let mut c = Collect(Vec::new());
    loaded.avatar.visit(&mut c);
    c.0
}

#[test]
fn a_run_keeps_its_clothing_mesh_and_loads_reuse_it() {
    let dir = std::env::temp_dir().join(format!("pica-clothing-init-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let capture = dir.join("capture");
    crate::common::generate_tiny_capture(&capture);
    let run = dir.join("run");
    crate::common::train_tiny_run(&capture, &run, &[]);
    let cached = run.join(pica::train::data::CLOTHING_INIT_FILE);
    // The run's clothing mesh, bit for bit what training was initialised from.
    let saved = pica::geometry::read_obj(&cached).unwrap().mesh;
    let source = pica::geometry::read_obj(&capture.join("garment_template.obj"))
        .unwrap()
        .mesh;
    assert_eq!(saved.faces, source.faces);
    assert!(
        saved
            .positions
            .iter()
            .zip(&source.positions)
            .all(|(a, b)| a.to_array().map(f32::to_bits) == b.to_array().map(f32::to_bits)),
        "the cached clothing mesh is not bit-identical"
    );
    pica::train::run::load_run(&run, None).unwrap();
    // Loading reads the cache: a damaged one is an error naming it.
    std::fs::write(&cached, "v 0 0 0\nf 1 2 3\n").unwrap();
    let e = pica::train::run::load_run(&run, None)
        .err()
        .expect("a damaged clothing_init.obj must not load")
        .to_string();
    assert!(e.contains("clothing_init.obj"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}
