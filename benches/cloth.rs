//! Implicit cloth solver: time per frame against vertex count (≈500, 2k, 8k vertices) on the
//! pinned square (falling from flat: the hardest frames) and the skirt on the moving capsule.
//!
//! `cargo bench --bench cloth` (release profile) runs the full sizes; any other invocation
//! (`cargo test --bench cloth`, dev profile) runs a quick smoke pass on small meshes.
//! Options after `--`: `--frames N` (default 10), `--sizes 0,1,2` (which of the three sizes).

use glam::DVec3;
use pica::cloth::Material;
use pica::cloth::scene::{self, Scene, SkirtResolution};
use pica::cloth::solver::{BodyStep, ClothModel, ClothSimulator, SolverConfig};
use std::time::Instant;

/// CPU time of this process so far (all threads), from Linux's per-task schedstat; `None`
/// elsewhere. Wall time alone misleads on a shared machine.
fn cpu_seconds() -> Option<f64> {
    let tasks = std::fs::read_dir("/proc/self/task").ok()?;
    let mut ns = 0u64;
    for t in tasks.flatten() {
        let text = std::fs::read_to_string(t.path().join("schedstat")).ok()?;
        ns += text.split_whitespace().next()?.parse::<u64>().ok()?;
    }
    Some(ns as f64 * 1e-9)
}

struct Row {
    scene: &'static str,
    vertices: usize,
    ms_per_frame: f64,
    cpu_ms_per_frame: f64,
    newton_per_frame: f64,
    cg_per_newton: f64,
    worst_gradient: f64,
}

fn run(scene: &Scene, frames: usize) -> Row {
    let config = SolverConfig::default();
    let model = ClothModel::new(
        scene.rest.clone(),
        scene.faces.clone(),
        &Material::default(),
        false,
    )
    .expect("scene meshes are valid");
    let mut sim = ClothSimulator::new(model, config, scene.pinned.clone()).expect("valid pins");
    let (mut newton, mut cg, mut worst) = (0usize, 0usize, 0.0f64);
    let clock = Instant::now();
    let cpu0 = cpu_seconds();
    for f in 0..frames {
        let body = scene.body.as_ref().map(|b| BodyStep {
            faces: &b.faces,
            start: &b.frames[f],
            end: &b.frames[f + 1],
        });
        let pins: Option<&[DVec3]> = scene.pin_trajectory.as_ref().map(|p| p[f + 1].as_slice());
        let r = sim.step(body, pins).expect("valid scene");
        newton += r.newton_iterations.iter().sum::<usize>();
        cg += r.cg_iterations;
        worst = worst.max(r.gradient_norm);
    }
    let secs = clock.elapsed().as_secs_f64();
    let cpu = match (cpu0, cpu_seconds()) {
        (Some(a), Some(b)) => b - a,
        _ => f64::NAN,
    };
    Row {
        scene: scene.name,
        vertices: scene.rest.len(),
        ms_per_frame: 1e3 * secs / frames as f64,
        cpu_ms_per_frame: 1e3 * cpu / frames as f64,
        newton_per_frame: newton as f64 / frames as f64,
        cg_per_newton: cg as f64 / newton.max(1) as f64,
        worst_gradient: worst,
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let full = args.iter().any(|a| a == "--bench");
    let frames = args
        .iter()
        .position(|a| a == "--frames")
        .and_then(|i| args.get(i + 1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(if full { 10 } else { 2 });
    // (square cells, skirt around × rings) giving ≈500, 2k, 8k vertices.
    let all: &[(usize, usize, usize)] = if full {
        &[(22, 40, 12), (44, 80, 25), (90, 160, 50)]
    } else {
        &[(8, 16, 6)]
    };
    let pick: Option<Vec<usize>> = args
        .iter()
        .position(|a| a == "--sizes")
        .and_then(|i| args.get(i + 1))
        .map(|v| v.split(',').filter_map(|t| t.parse().ok()).collect());
    let sizes: Vec<(usize, usize, usize)> = all
        .iter()
        .enumerate()
        .filter(|(i, _)| pick.as_ref().is_none_or(|p| p.contains(i)))
        .map(|(_, s)| *s)
        .collect();
    println!(
        "{:<7} {:>8} {:>10} {:>10} {:>8} {:>9} {:>9} {:>10}",
        "scene", "vertices", "ms/frame", "cpu ms/f", "ratio", "newton/f", "cg/newton", "worst |∇E|"
    );
    for make in [0, 1] {
        let mut base: Option<f64> = None;
        for &(cells, around, rings) in &sizes {
            let s = if make == 0 {
                scene::pinned_square(cells, 0.5, 1.0)
            } else {
                scene::skirt_on_capsule(frames, 30.0, SkirtResolution { around, rings })
            };
            let r = run(&s, frames);
            let b = *base.get_or_insert(r.cpu_ms_per_frame);
            println!(
                "{:<7} {:>8} {:>10.1} {:>10.1} {:>8.2} {:>9.1} {:>9.1} {:>10.2e}",
                r.scene,
                r.vertices,
                r.ms_per_frame,
                r.cpu_ms_per_frame,
                r.cpu_ms_per_frame / b,
                r.newton_per_frame,
                r.cg_per_newton,
                r.worst_gradient
            );
        }
    }
    println!(
        "ratio: CPU time per frame relative to the smallest mesh of the same scene ({frames} frames each)"
    );
}
