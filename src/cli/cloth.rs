//! `pica cloth …`

use anyhow::Context;
use clap::{Args, Subcommand};
use pica::cloth::Material;
use pica::cloth::energy::BendingRest;
use pica::cloth::eval::{EvalConfig, EvalSequence, evaluate};
use std::path::PathBuf;

#[derive(Debug, Subcommand)]
pub enum ClothCommand {
    /// HOOD's physics metrics of a cloth sequence: per-frame energy terms, total, gradient norm
    /// of the incremental potential, penetration fraction (ε = 1 mm); prints a table, writes JSON.
    Eval(EvalArgs),
}

#[derive(Debug, Args)]
pub struct EvalArgs {
    /// Sequence .npz: cloth_positions [T,V,3] + cloth_faces [F,3] (or a `pica cloth simulate`
    /// output: positions + faces), optional cloth_rest [V,3], material [4], body_positions
    /// [T,Vb,3] + body_faces [Fb,3].
    pub sequence: PathBuf,
    /// JSON output (default: SEQUENCE with extension .eval.json).
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Area density, kg/m² (default: the sequence's material, else HOOD's 0.20022).
    #[arg(long)]
    pub density: Option<f32>,
    /// Lamé μ, Pa (default 23600).
    #[arg(long)]
    pub lame_mu: Option<f32>,
    /// Lamé λ, Pa (default 44400).
    #[arg(long)]
    pub lame_lambda: Option<f32>,
    /// Bending stiffness, N·m (default 3.96e-5).
    #[arg(long)]
    pub bending: Option<f32>,
    /// Use HOOD's flat rest angles for bending instead of the rest mesh's angles.
    #[arg(long)]
    pub flat_bending: bool,
    /// Collision margin ε, m (default HOOD's metric 1e-3).
    #[arg(long)]
    pub collision_eps: Option<f64>,
    /// Collision weight (default HOOD's metric 1).
    #[arg(long)]
    pub collision_weight: Option<f64>,
    /// Margin of the penetration fraction, m (default 1e-3).
    #[arg(long)]
    pub penetration_eps: Option<f64>,
}

pub fn run(cmd: ClothCommand) -> anyhow::Result<()> {
    match cmd {
        ClothCommand::Eval(args) => eval(args),
    }
}

fn eval(args: EvalArgs) -> anyhow::Result<()> {
    let seq = EvalSequence::load_npz(&args.sequence)
        .with_context(|| format!("loading cloth sequence {}", args.sequence.display()))?;
    let mut config = EvalConfig::default();
    // The sequence's own material when it records one (a simulator's output), else HOOD's default.
    let d = seq.material.unwrap_or_default();
    config.material = Material::from_array([
        args.density.unwrap_or(d.density),
        args.lame_mu.unwrap_or(d.lame_mu),
        args.lame_lambda.unwrap_or(d.lame_lambda),
        args.bending.unwrap_or(d.bending),
    ])?;
    if args.flat_bending {
        config.params.bending_rest = BendingRest::Flat;
    }
    if let Some(e) = args.collision_eps {
        config.params.collision.eps = e;
    }
    if let Some(w) = args.collision_weight {
        config.params.collision.weight = w;
    }
    if let Some(e) = args.penetration_eps {
        config.penetration_eps = e;
    }
    let steps = seq.frame_count().saturating_sub(2) as u64;
    let bar = indicatif::ProgressBar::new(steps).with_style(
        indicatif::ProgressStyle::with_template("eval {bar:40} {pos}/{len} frames {eta}")?,
    );
    let report = evaluate(&seq, &config, |_| bar.inc(1))?;
    bar.finish_and_clear();
    print!("{}", report.table());
    let json = args
        .json
        .unwrap_or_else(|| args.sequence.with_extension("eval.json"));
    report.write_json(&json)?;
    println!("wrote {}", json.display());
    Ok(())
}
