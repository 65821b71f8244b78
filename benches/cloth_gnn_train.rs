//! One cloth-GNN training step's network work on an autodiff device, by phase: the step
//! (body edges, features, forward, integration) and the backward of a loss on its output, at
//! widths 32, 64 and 128, with the GNN's hot ops (`pica::ops`: row gather and scatter-add,
//! dense layer, LayerNorm) on pica's host kernels ([`OpsPath::Auto`]) and on Burn's own tensor
//! ops ([`OpsPath::Burn`]) side by side in one run.
//!
//! Garments: the skirt scene (`scene::skirt_on_capsule`) at 48×14 = 672 vertices (the training
//! garments' size, `configs/gnn-train.toml`), 120×25 = 3 000 and 160×50 = 8 000 on its capsule
//! body; the cloth starts at rest so every cloth vertex near the body has a body edge. The loss
//! is `Σ a²` over the predicted accelerations (the backward cost is the network's, not the
//! energy terms').
//!
//! `cargo bench --bench cloth_gnn_train` (release profile) runs the full set; any other
//! invocation (`cargo test --bench cloth_gnn_train`) runs a smoke pass on a small skirt at width
//! 16. Options after `--`: `--steps N` (default 5 timed after one untimed), `--sizes 0,1,2`,
//! `--widths 32,64`.

#![allow(deprecated)] // burn 0.22 marks NdArray deprecated in favour of Flex.

use glam::Vec3;
use pica::cloth::Material;
use pica::cloth::garment::Garment;
use pica::cloth::gnn::{ClothGnn, ClothGraph, GnnConfig, NodeType, StepState};
use pica::cloth::scene::{self, SkirtResolution};
use pica::ops::{OpsPath, set_ops_path};
use std::time::Instant;

fn arg<T: std::str::FromStr>(args: &[String], name: &str) -> Option<T> {
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .and_then(|v| v.parse().ok())
}

fn list(args: &[String], name: &str) -> Option<Vec<usize>> {
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .map(|v| v.split(',').filter_map(|t| t.parse().ok()).collect())
}

fn f32s(p: &[glam::DVec3]) -> Vec<Vec3> {
    p.iter().map(|q| q.as_vec3()).collect()
}

/// Milliseconds per step and per backward, medians over `steps` timed steps.
fn time_steps(
    gnn: &ClothGnn,
    graph: &ClothGraph,
    state: &StepState<'_>,
    steps: usize,
) -> (f64, f64) {
    let mut forward = Vec::new();
    let mut backward = Vec::new();
    for k in 0..=steps {
        let clock = Instant::now();
        let out = gnn.step(graph, state).expect("step");
        let t_forward = clock.elapsed().as_secs_f64();
        let clock = Instant::now();
        let grads = out.acceleration.square().sum().backward();
        std::hint::black_box(&grads);
        let t_backward = clock.elapsed().as_secs_f64();
        if k > 0 {
            forward.push(1e3 * t_forward);
            backward.push(1e3 * t_backward);
        }
    }
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    (median(&mut forward), median(&mut backward))
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let full = args.iter().any(|a| a == "--bench");
    let steps: usize = arg(&args, "--steps").unwrap_or(if full { 5 } else { 1 });
    let all: Vec<(usize, usize)> = if full {
        vec![(48, 14), (120, 25), (160, 50)]
    } else {
        vec![(16, 6)]
    };
    let sizes: Vec<(usize, usize)> = match list(&args, "--sizes") {
        Some(p) => all
            .iter()
            .enumerate()
            .filter(|(i, _)| p.contains(i))
            .map(|(_, s)| *s)
            .collect(),
        None => all,
    };
    let widths = list(&args, "--widths").unwrap_or(if full { vec![32, 64, 128] } else { vec![16] });
    let device = burn::tensor::Device::ndarray().autodiff();
    println!(
        "{:>8} {:>6} {:>14} {:>14} {:>14} {:>14} {:>9}",
        "vertices",
        "width",
        "burn step ms",
        "burn bwd ms",
        "host step ms",
        "host bwd ms",
        "speed-up"
    );
    for (around, rings) in sizes {
        let scene = scene::skirt_on_capsule(3, 30.0, SkirtResolution { around, rings });
        let b = scene.body.as_ref().expect("the skirt has a body");
        let faces: Vec<[u32; 3]> = scene.faces.iter().map(|f| f.map(|v| v as u32)).collect();
        let garment = Garment::from_f64(scene.rest.clone(), faces).expect("valid garment");
        let body_faces: Vec<[u32; 3]> = b.faces.iter().map(|f| f.map(|v| v as u32)).collect();
        let body: Vec<Vec<Vec3>> = b.frames.iter().map(|f| f32s(f)).collect();
        let types = vec![NodeType::Obstacle; body[0].len()];
        let rest = f32s(&scene.rest);
        let zero = vec![Vec3::ZERO; rest.len()];
        let state = StepState {
            cloth_prev: &rest,
            cloth_pos: &rest,
            cloth_target: &rest,
            cloth_velocity: &zero,
            body_prev: &body[0],
            body_pos: &body[1],
            body_next: &body[2],
            body_faces: &body_faces,
            body_type: &types,
            timestep: 1.0 / 30.0,
            material: Material::default(),
        };
        for &w in &widths {
            let config = GnnConfig::cpu(w);
            let graph =
                ClothGraph::new(&garment, &scene.pinned, config.coarse_levels).expect("graph");
            let mut gnn = ClothGnn::new(config, &device).expect("valid config");
            gnn.step_accumulating(&graph, &state).expect("step");
            set_ops_path(OpsPath::Burn);
            let (burn_step, burn_bwd) = time_steps(&gnn, &graph, &state, steps);
            set_ops_path(OpsPath::Auto);
            let (host_step, host_bwd) = time_steps(&gnn, &graph, &state, steps);
            println!(
                "{:>8} {:>6} {:>14.1} {:>14.1} {:>14.1} {:>14.1} {:>9.2}",
                rest.len(),
                w,
                burn_step,
                burn_bwd,
                host_step,
                host_bwd,
                (burn_step + burn_bwd) / (host_step + host_bwd)
            );
        }
    }
    println!(
        "ndarray + autodiff, f32, HOOD postcvpr's 15 blocks; medians of {steps} steps after one untimed"
    );
}
