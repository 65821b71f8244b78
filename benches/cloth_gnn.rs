//! One cloth-GNN step (graph update + features + forward, HOOD postcvpr's schedule) at widths
//! 32, 64 and 128, against one implicit-solver frame on the same garment and motion, in one run;
//! the GNN on pica's host ops (`pica::ops`) and, for comparison, on Burn's own tensor ops.
//!
//! Garments: the skirt scene (`scene::skirt_on_capsule`) at 60×12 = 720 vertices (the size of
//! the demo skirt), 120×25 = 3 000 and 160×50 = 8 000, on its swaying capsule body. The GNN has
//! random weights with normalisers accumulated on the scene's first frame (timing does not
//! depend on the weights).
//!
//! `cargo bench --bench cloth_gnn` (release profile) runs the full set; any other invocation
//! (`cargo test --bench cloth_gnn`) runs a smoke pass on a small skirt at width 16.
//! Options after `--`: `--frames N` (default 3), `--sizes 0,1,2`, `--widths 32,64`,
//! `--architecture "f,c0|d:c0,c1|d:c1|u:c0,c1|u:f,c0"` (default HOOD's 15 blocks), `--no-solver`.

#![allow(deprecated)] // burn 0.22 marks NdArray deprecated in favour of Flex.

use glam::Vec3;
use pica::cloth::Material;
use pica::cloth::driver::{BodyFrame, ClothDriver};
use pica::cloth::garment::Garment;
use pica::cloth::gnn::{
    ClothGnn, ClothGraph, GnnConfig, GnnDriver, NodeType, StepState, build_features,
};
use pica::cloth::scene::{self, Scene, SkirtResolution};
use pica::cloth::solver::{BodyStep, ClothModel, ClothSimulator, SolverConfig};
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

/// Milliseconds per frame of the implicit solver on `scene`.
fn solver_ms(scene: &Scene, frames: usize) -> f64 {
    let model = ClothModel::new(
        scene.rest.clone(),
        scene.faces.clone(),
        &Material::default(),
        false,
    )
    .expect("valid scene");
    let mut sim = ClothSimulator::new(model, SolverConfig::default(), scene.pinned.clone())
        .expect("valid pins");
    let clock = Instant::now();
    for f in 0..frames {
        let b = scene.body.as_ref().expect("the skirt has a body");
        let body = BodyStep {
            faces: &b.faces,
            start: &b.frames[f],
            end: &b.frames[f + 1],
        };
        let pins = scene.pin_trajectory.as_ref().map(|p| p[f + 1].as_slice());
        sim.step(Some(body), pins).expect("valid scene");
    }
    1e3 * clock.elapsed().as_secs_f64() / frames as f64
}

struct GnnTimes {
    features_ms: f64,
    step_ms: f64,
    body_edges: usize,
}

/// Milliseconds per GNN step (after the warm start) and of its feature building alone.
fn gnn_ms(scene: &Scene, width: usize, architecture: Option<&str>, frames: usize) -> GnnTimes {
    let device = burn::tensor::Device::ndarray();
    let mut config = GnnConfig::cpu(width);
    if let Some(a) = architecture {
        config.architecture = a.to_string();
    }
    let mut gnn = ClothGnn::new(config.clone(), &device).expect("valid config");
    let b = scene.body.as_ref().expect("the skirt has a body");
    let faces: Vec<[u32; 3]> = scene.faces.iter().map(|f| f.map(|v| v as u32)).collect();
    let garment = Garment::from_f64(scene.rest.clone(), faces).expect("valid garment");
    let graph = ClothGraph::new(&garment, &scene.pinned, config.coarse_levels).expect("graph");
    let body_faces: Vec<[u32; 3]> = b.faces.iter().map(|f| f.map(|v| v as u32)).collect();
    let body: Vec<Vec<Vec3>> = b.frames.iter().map(|f| f32s(f)).collect();
    let types = vec![NodeType::Obstacle; body[0].len()];
    let rest = f32s(&scene.rest);
    let zero = vec![Vec3::ZERO; rest.len()];
    let state = |k: usize| StepState {
        cloth_prev: &rest,
        cloth_pos: &rest,
        cloth_target: &rest,
        cloth_velocity: &zero,
        body_prev: &body[k],
        body_pos: &body[k + 1],
        body_next: &body[k + 2],
        body_faces: &body_faces,
        body_type: &types,
        timestep: 1.0 / 30.0,
        material: Material::default(),
    };
    gnn.step_accumulating(&graph, &state(0)).expect("step");
    gnn.normalizers.output.acc_sum_squared = vec![1e-6; 3];
    gnn.normalizers.output.acc_count = 1.0;
    // Feature building alone (graph update: body edges, normals, edge features).
    let clock = Instant::now();
    let mut body_edges = 0;
    for k in 0..frames {
        let mut norms = gnn.normalizers.clone();
        let f = build_features(&graph, &state(k % 2), 0.03, &mut norms, false).expect("features");
        body_edges = f.body_edges.len();
    }
    let features_ms = 1e3 * clock.elapsed().as_secs_f64() / frames as f64;
    let mut driver = GnnDriver::new(
        gnn,
        scene.rest.clone(),
        &scene.faces,
        scene.pinned.clone(),
        Material::default(),
    )
    .expect("driver");
    driver
        .start(
            Some(BodyFrame {
                faces: &b.faces,
                positions: &b.frames[0],
            }),
            scene.pin_trajectory.as_ref().map(|p| p[0].as_slice()),
        )
        .expect("warm start");
    let clock = Instant::now();
    for f in 0..frames {
        let body = BodyStep {
            faces: &b.faces,
            start: &b.frames[f],
            end: &b.frames[f + 1],
        };
        let pins = scene.pin_trajectory.as_ref().map(|p| p[f + 1].as_slice());
        driver.step(Some(body), pins).expect("step");
    }
    GnnTimes {
        features_ms,
        step_ms: 1e3 * clock.elapsed().as_secs_f64() / frames as f64,
        body_edges,
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let full = args.iter().any(|a| a == "--bench");
    let frames: usize = arg(&args, "--frames").unwrap_or(if full { 3 } else { 1 });
    let all: Vec<(usize, usize)> = if full {
        vec![(60, 12), (120, 25), (160, 50)]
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
    let with_solver = !args.iter().any(|a| a == "--no-solver");
    let architecture: Option<String> = arg(&args, "--architecture");
    println!(
        "{:>8} {:>10} {:>6} {:>12} {:>12} {:>16} {:>11} {:>12}",
        "vertices",
        "body edges",
        "width",
        "features ms",
        "gnn step ms",
        "(Burn's ops) ms",
        "solver ms",
        "gnn/solver"
    );
    for (around, rings) in sizes {
        let scene = scene::skirt_on_capsule(frames + 2, 30.0, SkirtResolution { around, rings });
        let solver = if with_solver {
            solver_ms(&scene, frames)
        } else {
            f64::NAN
        };
        for &w in &widths {
            set_ops_path(OpsPath::Burn);
            let reference = gnn_ms(&scene, w, architecture.as_deref(), frames);
            set_ops_path(OpsPath::Auto);
            let g = gnn_ms(&scene, w, architecture.as_deref(), frames);
            println!(
                "{:>8} {:>10} {:>6} {:>12.1} {:>12.1} {:>16.1} {:>11.1} {:>12.2}",
                scene.rest.len(),
                g.body_edges,
                w,
                g.features_ms,
                g.step_ms,
                reference.step_ms,
                solver,
                g.step_ms / solver
            );
        }
    }
    println!(
        "gnn step: body edges + features + forward ({}) + integration (ndarray, f32); solver: one implicit frame (default [solver] config); {frames} frames each",
        architecture
            .as_deref()
            .unwrap_or("HOOD postcvpr, 15 blocks")
    );
}
