//! Does a cloth-GNN checkpoint beat coasting on its own training distribution?
//!
//! `cargo run --release --example gnn_training_gap -- RUN CHECKPOINT.bpk [SAMPLES] [FIRST_IT] [key=value …]`
//!
//! (`key=value`: config overrides of the samples, e.g. `train.noise=0` for clean states.)
//!
//! Rebuilds RUN's training set (its `config.resolved.toml`, the solver tracks from
//! `RUN/solver_states.npz`), draws `SAMPLES` training samples from iteration `FIRST_IT` on (far
//! past the run's own iterations by default, so they are fresh draws of the same
//! distribution), rolls each out with the checkpoint as training would (no optimiser steps),
//! and for every rollout step compares the incremental potential at the prediction `E(x̂)` with
//! the potential at the inertial guess `E(x̃)` (free vertices at `x + v`, pinned ones at their
//! targets). Prints, per kind of start (solver state, LBS garment, warm start), the share of
//! steps where the model beats coasting, the median of `E(x̂) − E(x̃)` and the mean distance
//! `|x̂ − x̃|` of the free vertices. A model that cannot beat coasting on its training samples is
//! not learning; one that does there but not on solver sequences is meeting a distribution shift.

use anyhow::{Context, Result};
use glam::DVec3;
use pica::cloth::energy::{HostBodyStep, potential_and_gradient};
use pica::cloth::gnn::ClothGnn;
use pica::cloth::gnn::train::loss::body_correspondence;
use pica::cloth::gnn::train::{GnnTrainConfig, GnnTrainer, Sample, TrainingSet, add_solver_tracks};
use std::path::PathBuf;

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().collect();
    if args.len() < 3 {
        anyhow::bail!(
            "usage: gnn_training_gap RUN CHECKPOINT.bpk [SAMPLES] [FIRST_IT] [key=value …]"
        );
    }
    let run = PathBuf::from(&args[1]);
    let model = PathBuf::from(&args[2]);
    let samples: usize = args.get(3).map_or(Ok(60), |s| s.parse())?;
    let first: usize = args.get(4).map_or(Ok(1_000_000), |s| s.parse())?;
    let overrides: Vec<String> = args.iter().skip(5).cloned().collect();
    let config: GnnTrainConfig =
        pica::config::load_config(&run.join("config.resolved.toml"), &overrides)?;
    let mut set = TrainingSet::build(
        &config.data,
        config.runtime.seed,
        config.model.coarse_levels,
    )?;
    add_solver_tracks(
        &mut set,
        &config.data,
        config.runtime.seed,
        Some(&run.join("solver_states.npz")),
        || {},
    )?;
    // `EXPORT_TRACK=K:PATH`: write solver track K as a cloth sequence with its body (the
    // layout `pica cloth gnn eval --sequence` reads) and stop.
    if let Ok(spec) = std::env::var("EXPORT_TRACK") {
        let (k, path) = spec.split_once(':').context("EXPORT_TRACK=K:PATH")?;
        let track = &set.solver_tracks[k.parse::<usize>()?];
        let case = &set.cases[track.case];
        let g = &set.garments[case.garment];
        let motion = &set.motions[case.motion];
        let flat = |frames: &[Vec<glam::Vec3>]| {
            let v: Vec<f32> = frames
                .iter()
                .flat_map(|f| f.iter().flat_map(|p| p.to_array()))
                .collect();
            ndarray::Array3::from_shape_vec((frames.len(), frames[0].len(), 3), v).unwrap()
        };
        let mut out = pica::io::npz::NpzOut::create(path)?;
        out.add("cloth_positions", &flat(&track.frames))?;
        let faces: Vec<i64> = g.faces.iter().flat_map(|f| f.map(|v| v as i64)).collect();
        out.add(
            "cloth_faces",
            &ndarray::Array2::from_shape_vec((g.faces.len(), 3), faces)?,
        )?;
        let rest: Vec<f32> = g
            .garment
            .rest
            .iter()
            .flat_map(|p| p.as_vec3().to_array())
            .collect();
        out.add(
            "cloth_rest",
            &ndarray::Array2::from_shape_vec((g.garment.rest.len(), 3), rest)?,
        )?;
        out.add("body_positions", &flat(&motion.frames))?;
        let bf: Vec<i64> = set
            .body_faces
            .iter()
            .flat_map(|f| f.map(|v| v as i64))
            .collect();
        out.add(
            "body_faces",
            &ndarray::Array2::from_shape_vec((set.body_faces.len(), 3), bf)?,
        )?;
        let pinned: Vec<i64> = g.pinned.iter().map(|&v| v as i64).collect();
        out.add("pinned", &ndarray::Array1::from(pinned))?;
        out.finish()?;
        println!(
            "wrote track {k} (case {}, {} on {}) to {path}",
            track.case, g.name, motion.name
        );
        return Ok(());
    }
    let scratch = std::env::temp_dir().join(format!("gnn-gap-{}", std::process::id()));
    let mut cfg = config.clone();
    cfg.train.warmup_iterations = 0;
    let mut trainer = GnnTrainer::with_set(cfg.clone(), set, &scratch, false)?;
    #[allow(deprecated)]
    let device = burn::tensor::Device::ndarray().autodiff();
    trainer.gnn = ClothGnn::load(&model, &device).context("loading the checkpoint")?;
    let timesteps = (cfg.model.initial_timestep, cfg.model.regular_timestep);
    // (kind, E(x̂) − E(x̃), distance) per step.
    let mut rows: Vec<(&'static str, f64, f64)> = Vec::new();
    for k in 0..samples {
        let it = first + k;
        let sample = Sample::draw(&trainer.set, &cfg.train, cfg.runtime.seed, it, timesteps)?;
        let records = trainer.evaluate_sample(it)?;
        let case = &trainer.set.cases[sample.case];
        let tg = &trainer.set.garments[case.garment];
        let mut pinned = vec![false; tg.garment.rest.len()];
        for &v in &tg.pinned {
            pinned[v] = true;
        }
        for (step, r) in records.iter().enumerate() {
            let kind = if sample.solver_track.is_some() {
                "solver start"
            } else if sample.warm_start && step == 0 {
                "warm start (step 0)"
            } else if sample.warm_start {
                "after a warm start"
            } else {
                "LBS start"
            };
            let x_t: Vec<DVec3> = r.x_t.iter().map(|p| p.as_dvec3()).collect();
            let prev: Vec<DVec3> = r.x_prev.iter().map(|p| p.as_dvec3()).collect();
            let v_t: Vec<DVec3> = x_t.iter().zip(&prev).map(|(a, b)| *a - *b).collect();
            let pred: Vec<DVec3> = r.prediction.iter().map(|p| p.as_dvec3()).collect();
            let coast: Vec<DVec3> = (0..x_t.len())
                .map(|v| if pinned[v] { pred[v] } else { x_t[v] + v_t[v] })
                .collect();
            let energy = |x: &[DVec3]| -> Result<f64> {
                let (values, _) = if r.body_t.is_empty() {
                    potential_and_gradient(
                        &tg.garment,
                        &r.material,
                        x,
                        &x_t,
                        &v_t,
                        None,
                        &r.params,
                    )?
                } else {
                    let corr = body_correspondence(&x_t, &r.body_t, &trainer.set.body_faces)?;
                    let y_t: Vec<DVec3> = r.body_t.iter().map(|p| p.as_dvec3()).collect();
                    let y_next: Vec<DVec3> = r.body_next.iter().map(|p| p.as_dvec3()).collect();
                    potential_and_gradient(
                        &tg.garment,
                        &r.material,
                        x,
                        &x_t,
                        &v_t,
                        Some(HostBodyStep {
                            y_t: &y_t,
                            y_next: &y_next,
                            faces: &trainer.set.body_faces,
                            correspondence: &corr,
                        }),
                        &r.params,
                    )?
                };
                Ok(values.total())
            };
            let gap = energy(&pred)? - energy(&coast)?;
            let free: Vec<usize> = (0..x_t.len()).filter(|&v| !pinned[v]).collect();
            let dist = free
                .iter()
                .map(|&v| (pred[v] - coast[v]).length())
                .sum::<f64>()
                / free.len().max(1) as f64;
            rows.push((kind, gap, dist));
        }
    }
    let _ = std::fs::remove_dir_all(&scratch);
    println!("| start | steps | beats coasting | median E(x̂) − E(x̃) (J) | mean |x̂ − x̃| (mm) |");
    println!("|---|---|---|---|---|");
    for kind in [
        "solver start",
        "LBS start",
        "warm start (step 0)",
        "after a warm start",
    ] {
        let mut gaps: Vec<f64> = rows.iter().filter(|r| r.0 == kind).map(|r| r.1).collect();
        if gaps.is_empty() {
            continue;
        }
        let dists: Vec<f64> = rows.iter().filter(|r| r.0 == kind).map(|r| r.2).collect();
        gaps.sort_by(f64::total_cmp);
        let beats = gaps.iter().filter(|g| **g < 0.0).count();
        println!(
            "| {kind} | {} | {:.0}% | {:.4} | {:.2} |",
            gaps.len(),
            100.0 * beats as f64 / gaps.len() as f64,
            gaps[gaps.len() / 2],
            1e3 * dists.iter().sum::<f64>() / dists.len() as f64
        );
    }
    Ok(())
}
