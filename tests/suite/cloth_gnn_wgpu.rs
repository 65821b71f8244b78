//! The cloth GNN on wgpu: one step of a model moved from ndarray reproduces the ndarray step,
//! and training iterations with `runtime.backend = "wgpu"` (features, the network, the
//! incremental-potential loss, autodiff, Adam) reproduce the ndarray run's losses.
//!
//! Needs a wgpu adapter with f32 atomic add (Mesa lavapipe on CPU-only Linux); see
//! `tests/suite/splat_wgpu.rs`. Under `CI=true` a missing adapter fails the test.
#![cfg(feature = "wgpu")]
#![allow(deprecated)] // burn 0.22 marks NdArray deprecated in favour of Flex.

use crate::common;

use glam::Vec3;
use pica::cloth::Material;
use pica::cloth::garment::Garment;
use pica::cloth::gnn::train::{GnnTrainConfig, GnnTrainer, TrainingSet};
use pica::cloth::gnn::{ClothGnn, ClothGraph, GnnConfig, NodeType, StepState, tensor_rows};
use pica::cloth::scene::{SkirtResolution, pinned_square, skirt_on_capsule};
use pica::config::BackendKind;
use std::path::Path;

fn tiny(width: usize) -> GnnConfig {
    GnnConfig {
        latent_size: width,
        seed: 5,
        ..GnnConfig::hood_postcvpr()
    }
}

#[test]
fn gnn_step_on_wgpu_matches_ndarray() {
    let Some(wgpu) = common::wgpu_device("gnn_step_on_wgpu_matches_ndarray") else {
        return;
    };
    let scene = skirt_on_capsule(
        3,
        30.0,
        SkirtResolution {
            around: 12,
            rings: 5,
        },
    );
    let faces: Vec<[u32; 3]> = scene.faces.iter().map(|f| f.map(|v| v as u32)).collect();
    let garment = Garment::from_f64(scene.rest.clone(), faces).unwrap();
    let config = tiny(16);
    let graph = ClothGraph::new(&garment, &scene.pinned, config.coarse_levels).unwrap();
    let b = scene.body.as_ref().unwrap();
    let body: Vec<Vec<Vec3>> = b
        .frames
        .iter()
        .map(|f| f.iter().map(|p| p.as_vec3()).collect())
        .collect();
    let body_faces: Vec<[u32; 3]> = b.faces.iter().map(|f| f.map(|v| v as u32)).collect();
    let types = vec![NodeType::Obstacle; body[0].len()];
    let rest: Vec<Vec3> = scene.rest.iter().map(|p| p.as_vec3()).collect();
    let moved: Vec<Vec3> = rest
        .iter()
        .map(|p| *p + Vec3::new(0.0, -0.004, 0.002))
        .collect();
    let vel: Vec<Vec3> = moved.iter().zip(&rest).map(|(a, b)| *a - *b).collect();
    let state = StepState {
        cloth_prev: &rest,
        cloth_pos: &moved,
        cloth_target: &rest,
        cloth_velocity: &vel,
        body_prev: &body[0],
        body_pos: &body[1],
        body_next: &body[2],
        body_faces: &body_faces,
        body_type: &types,
        timestep: 1.0 / 30.0,
        material: Material::default(),
    };
    let ndarray = burn::tensor::Device::ndarray();
    let mut cpu = ClothGnn::new(config, &ndarray).unwrap();
    cpu.step_accumulating(&graph, &state).unwrap();
    let gpu = ClothGnn::from_bytes(cpu.to_bytes().unwrap(), Path::new("<memory>"), &wgpu).unwrap();
    let a = tensor_rows(cpu.step(&graph, &state).unwrap().acceleration).unwrap();
    let g = tensor_rows(gpu.step(&graph, &state).unwrap().acceleration).unwrap();
    let scale = a.iter().map(|v| v.length()).fold(0.0f32, f32::max);
    assert!(scale > 0.0);
    for (i, (x, y)) in a.iter().zip(&g).enumerate() {
        assert!(
            (*x - *y).length() <= 1e-4 * scale,
            "vertex {i}: ndarray {x} vs wgpu {y}"
        );
    }
}

#[test]
fn gnn_training_on_wgpu_matches_ndarray() {
    if common::wgpu_device("gnn_training_on_wgpu_matches_ndarray").is_none() {
        return;
    }
    let run = |backend: BackendKind| {
        let mut c = GnnTrainConfig {
            model: tiny(8),
            ..GnnTrainConfig::default()
        };
        c.runtime.backend = backend;
        c.train.warmup_iterations = 2;
        c.train.learning_rate = 1e-3;
        c.data.material = Some(Material::default());
        let dir =
            std::env::temp_dir().join(format!("pica-gnn-wgpu-{}-{backend:?}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let scene = pinned_square(6, 0.4, 1.0);
        let set = TrainingSet::from_scene(&scene, c.model.coarse_levels).unwrap();
        let mut t = GnnTrainer::with_set(c, set, &dir, false).unwrap();
        let losses: Vec<f64> = (0..5).map(|_| t.iterate().unwrap().total).collect();
        let _ = std::fs::remove_dir_all(&dir);
        losses
    };
    let cpu = run(BackendKind::Ndarray);
    let gpu = run(BackendKind::Wgpu);
    for (i, (a, b)) in cpu.iter().zip(&gpu).enumerate() {
        // Iterations 0–1 accumulate the normalisers only; 2–4 take Adam steps.
        let rel = if i < 3 { 1e-4 } else { 1e-3 };
        assert!(
            a.is_finite() && (a - b).abs() <= rel * a.abs().max(b.abs()),
            "iteration {i}: ndarray {a:e} vs wgpu {b:e}"
        );
    }
}
