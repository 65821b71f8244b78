//! `pica cloth gnn …`: training the cloth GNN self-supervised (`train`) and its one-step quality
//! against the implicit solver on a sequence (`eval`).

use anyhow::Context;
use clap::{Args, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use pica::cloth::energy::PotentialParams;
use pica::cloth::eval::EvalSequence;
use pica::cloth::gnn::eval::one_step_eval;
use pica::cloth::gnn::train::{GnnTrainConfig, GnnTrainer};
use std::path::{Path, PathBuf};

#[derive(Debug, Subcommand)]
pub enum GnnCommand {
    /// Train a cloth GNN self-supervised (HOOD's recipe on pica's energies); writes
    /// RUN/model.bpk, metrics.jsonl, checkpoints/, summary.json.
    Train(TrainArgs),
    /// One-step quality against the implicit solver, teacher-forced on a sequence: the gap
    /// ratio (E(x_gnn) − E(x*)) / (E(x̃) − E(x*)) per frame; prints a summary, writes JSON.
    Eval(EvalArgs),
}

#[derive(Debug, Args)]
pub struct TrainArgs {
    /// Training config (e.g. configs/gnn-train.toml; default: the built-in defaults).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Config overrides, e.g. --set train.iterations=500.
    #[arg(long = "set")]
    pub overrides: Vec<String>,
    /// Run folder.
    #[arg(long)]
    pub out: PathBuf,
    /// Continue the newest checkpoint in --out.
    #[arg(long)]
    pub resume: bool,
}

#[derive(Debug, Args)]
pub struct EvalArgs {
    /// The model (.bpk, or a HOOD .pth; default: the shipped assets/cloth/gnn-cpu.bpk).
    #[arg(long)]
    pub gnn: Option<PathBuf>,
    /// A GNN config ([model] table) for a .pth checkpoint.
    #[arg(long)]
    pub gnn_config: Option<PathBuf>,
    /// A sequence with its body: a `pica cloth simulate` output or a synthetic capture's
    /// ground_truth/cloth.npz.
    #[arg(long)]
    pub sequence: PathBuf,
    /// Material "density,mu,lambda,bending" (default: the sequence's, else HOOD's defaults).
    #[arg(long)]
    pub material: Option<String>,
    /// JSON output (default: SEQUENCE with extension .gnn-eval.json).
    #[arg(long)]
    pub json: Option<PathBuf>,
}

pub fn run(cmd: GnnCommand) -> anyhow::Result<()> {
    match cmd {
        GnnCommand::Train(a) => train(a),
        GnnCommand::Eval(a) => eval(a),
    }
}

fn train(args: TrainArgs) -> anyhow::Result<()> {
    let config: GnnTrainConfig = match &args.config {
        Some(p) => pica::config::load_config(p, &args.overrides)?,
        None => pica::config::parse_config(Path::new("<defaults>"), "", &args.overrides)?,
    };
    eprintln!(
        "building the training set (bodies, motions, garments; {} cases by the implicit solver)…",
        config.data.solver_cases
    );
    let show = std::io::IsTerminal::is_terminal(&std::io::stderr());
    let mut trainer = GnnTrainer::new(config, &args.out, args.resume, show)
        .with_context(|| format!("starting the GNN training run in {}", args.out.display()))?;
    eprintln!(
        "{} garments × motions = {} cases, {} frames each ({} simulated by the solver); model width {}, {} blocks",
        trainer.set.garments.len(),
        trainer.set.cases.len(),
        trainer.set.frame_count(),
        trainer.set.solver_tracks.len(),
        trainer.config.model.latent_size,
        trainer.gnn.schedule().blocks.len()
    );
    let summary = trainer.run(show)?;
    println!(
        "trained {} iterations ({} optimiser steps) in {:.0} s; final loss {:.4e}; model {}",
        summary.iterations,
        summary.optimizer_steps,
        summary.elapsed_s,
        summary.final_loss,
        args.out.join("model.bpk").display()
    );
    Ok(())
}

fn eval(args: EvalArgs) -> anyhow::Result<()> {
    let seq = EvalSequence::load_npz(&args.sequence)?;
    let material = match &args.material {
        Some(m) => super::cloth::parse_material(m)?,
        None => seq.material.unwrap_or_default(),
    };
    let model_config = match &args.gnn_config {
        Some(p) => {
            let c: pica::cloth::gnn::GnnFileConfig = pica::config::load_config(p, &[])?;
            Some(c.model)
        }
        None => None,
    };
    #[allow(deprecated)]
    let device = burn::tensor::Device::ndarray();
    let path = args.gnn.clone().unwrap_or_else(super::cloth::shipped_gnn);
    let gnn = pica::cloth::gnn::checkpoint::load_model(&path, model_config, &device)
        .with_context(|| format!("loading the cloth GNN {}", path.display()))?;
    let bar = ProgressBar::new(seq.frame_count().saturating_sub(2) as u64);
    bar.set_style(
        ProgressStyle::with_template("eval   [{elapsed_precise}] {bar:30} {pos}/{len}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let report = one_step_eval(&gnn, &seq, material, &PotentialParams::default(), |_| {
        bar.inc(1)
    })?;
    bar.finish_and_clear();
    let json = args
        .json
        .clone()
        .unwrap_or_else(|| args.sequence.with_extension("gnn-eval.json"));
    let bytes = serde_json::to_vec_pretty(&report)?;
    pica::io::write_atomic(&json, &bytes)?;
    println!(
        "gap ratio over {} of {} frames: mean {:.4}, median {:.4}, p95 {:.4}; mean distance to the solver {:.2} mm; {:.1} ms per GNN step",
        report.scored_frames,
        report.frames.len(),
        report.gap_ratio_mean,
        report.gap_ratio_median,
        report.gap_ratio_p95,
        report.distance_mean * 1e3,
        report.seconds_per_step * 1e3
    );
    println!("wrote {}", json.display());
    Ok(())
}
