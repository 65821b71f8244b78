//! Stage-1 training with `runtime.backend = "wgpu"`: the whole loop (avatar posing, colour MLP,
//! the splatting kernels, every loss, autodiff, Adam) on wgpu reproduces the ndarray run of the
//! same config step by step, and so does the evaluation of the trained avatar.
//!
//! Needs a wgpu adapter with f32 atomic add (Mesa lavapipe on CPU-only Linux); see
//! `tests/suite/splat_wgpu.rs`. Under `CI=true` a missing adapter fails the test.
#![cfg(feature = "wgpu")]

use crate::common;

use crate::common::root;
use pica::train::Trainer;
use pica::train::config::TrainConfig;
use std::path::PathBuf;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("pica-train-wgpu-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn config(backend: &str) -> TrainConfig {
    let overrides = [
        format!("runtime.backend=\"{backend}\""),
        "train.iterations=3".to_string(),
        "train.eval_every=0".to_string(),
        "train.checkpoint_every=0".to_string(),
    ];
    pica::config::load_config(&root().join("configs/test.toml"), &overrides).unwrap()
}

/// `|a − b| ≤ rel·max(|a|, |b|) + 1e-7`.
fn assert_agree(what: &str, a: f64, b: f64, rel: f64) {
    assert!(
        a.is_finite() && b.is_finite() && (a - b).abs() <= rel * a.abs().max(b.abs()) + 1e-7,
        "{what}: ndarray {a:.8e} vs wgpu {b:.8e}"
    );
}

#[test]
fn wgpu_training_reproduces_ndarray_training() {
    if common::wgpu_device("wgpu training test").is_none() {
        return;
    }
    let capture = tmp("capture");
    common::generate_tiny_capture(&capture);

    let trainer = |backend: &str| -> (Trainer, PathBuf) {
        let run = tmp(backend);
        let t = Trainer::new(config(backend), &capture, &run, false).unwrap();
        (t, run)
    };
    let (mut cpu, cpu_run) = trainer("ndarray");
    let (mut gpu, gpu_run) = trainer("wgpu");
    for i in 0..3 {
        let (a, b) = (cpu.step().unwrap(), gpu.step().unwrap());
        assert_agree(&format!("step {i} loss"), a.total, b.total, 1e-4);
        assert_agree(&format!("step {i} PSNR"), a.psnr, b.psnr, 1e-4);
        assert_eq!(a.terms.len(), b.terms.len());
        for ((name, x), (name_b, y)) in a.terms.iter().zip(&b.terms) {
            assert_eq!(name, name_b);
            assert_agree(&format!("step {i} {name}"), *x, *y, 1e-3);
        }
    }
    // The trained avatars (after three Adam steps) render the held-out views alike.
    let views = cpu.periodic_views(2);
    let (a, b) = (
        cpu.evaluate(&views, None).unwrap(),
        gpu.evaluate(&views, None).unwrap(),
    );
    assert_agree("held-out PSNR", a.mean.psnr, b.mean.psnr, 1e-4);
    assert_agree("held-out SSIM", a.mean.ssim, b.mean.ssim, 1e-4);
    let (ia, ib) = (a.mean.label_iou, b.mean.label_iou);
    assert!(ia.is_some() && ib.is_some(), "label IoU scored on both");
    assert_agree("held-out label IoU", ia.unwrap(), ib.unwrap(), 1e-3);
    for dir in [capture, cpu_run, gpu_run] {
        let _ = std::fs::remove_dir_all(dir);
    }
}
