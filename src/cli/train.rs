//! `pica train`, `pica eval`: stage 1 of PICA (avatar reconstruction) and its evaluation.

use anyhow::Context;
use clap::{Args, ValueEnum};
use pica::train::config::{Protocol, TrainConfig};
use pica::train::run::{EvalOptions, evaluate_run, load_run};
use pica::train::{Trainer, report};
use std::path::{Path, PathBuf};

#[derive(Debug, Args)]
pub struct TrainArgs {
    /// Training config (TOML): configs/demo.toml, configs/test.toml, configs/ablation/*.toml.
    /// With --resume, defaults to RUN/config.resolved.toml.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Config overrides, e.g. --set train.iterations=500.
    #[arg(long = "set")]
    pub overrides: Vec<String>,
    /// Capture folder (ActorsHQ layout with smpl_params.npz; body_model.npz and
    /// garment_template.obj as `pica synth` writes). With --resume, defaults to RUN's.
    #[arg(long)]
    pub capture: Option<PathBuf>,
    /// Run folder (checkpoints, logs, snapshots).
    #[arg(long)]
    pub out: PathBuf,
    /// Continue the newest checkpoint in --out.
    #[arg(long)]
    pub resume: bool,
    /// Evaluate on the held-out cameras when training ends (writes OUT/eval and OUT/report).
    #[arg(long)]
    pub eval: bool,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum ProtocolArg {
    /// 3DGS: full frame PSNR, 11×11 Gaussian SSIM, LPIPS-Alex.
    Gs3d,
    /// ActorsHQ official: masked PSNR, scikit-image SSIM on uint8 mask crops, LPIPS-Alex.
    Actorshq,
}

#[derive(Debug, Args)]
pub struct EvalArgs {
    /// The run folder of `pica train`.
    pub run: PathBuf,
    /// Capture folder (default: the one the run trained on).
    #[arg(long)]
    pub capture: Option<PathBuf>,
    /// Metric protocol (default: the run config's eval.protocol).
    #[arg(long, value_enum)]
    pub protocol: Option<ProtocolArg>,
    /// Evaluate every n-th training frame (default: eval.frame_step).
    #[arg(long)]
    pub frame_step: Option<usize>,
    /// Skip LPIPS.
    #[arg(long)]
    pub no_lpips: bool,
    /// Side-by-side PNGs to write per set (default: eval.images).
    #[arg(long)]
    pub images: Option<usize>,
    /// Score only the held-out cameras that an N-camera even split also holds out, so runs with
    /// different training-view counts share test cameras (default: eval.held_out_of).
    #[arg(long)]
    pub held_out_of: Option<usize>,
    /// Output folder (default RUN/eval).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Also write, per driver, the held-out motion as motion.gif (first held-out camera) and the
    /// Gaussians of its middle frame as frame_NNNN.ply, next to the driver's panels.
    #[arg(long)]
    pub motion_outputs: bool,
    /// Also animate the held-out motion with these cloth drivers (comma-separated: solver, gnn)
    /// and score them beside LBS: images, label IoU, distance to the ground-truth garment.
    #[arg(long, value_delimiter = ',')]
    pub cloth: Vec<String>,
    /// The garment's material for --cloth: "default", a JSON file with a `material` object
    /// (pica cloth fit's fit.json) or "density,mu,lambda,bending".
    #[arg(long, default_value = "default")]
    pub material: String,
    /// The cloth GNN for --cloth gnn (default the shipped assets/cloth/gnn-cpu.bpk).
    #[arg(long)]
    pub gnn: Option<PathBuf>,
    /// The pinned waistband's width for --cloth, m (as pica animate).
    #[arg(long, default_value_t = 0.01)]
    pub pin_top: f64,
    /// Which vertices are pinned for --cloth (as pica animate --pin-rule).
    #[arg(long, default_value = "height-band")]
    pub pin_rule: pica::cloth::pins::PinRule,
    /// Driver steps with the body held at the motion's first frame (as pica animate).
    #[arg(long, default_value_t = 0)]
    pub settle_frames: usize,
    /// Solver overrides for --cloth solver, e.g. --set solver.substeps=2 (as pica animate).
    #[arg(long = "set")]
    pub overrides: Vec<String>,
}

fn resolve_config(args: &TrainArgs) -> anyhow::Result<TrainConfig> {
    let path = match (&args.config, args.resume) {
        (Some(p), _) => p.clone(),
        (None, true) => args.out.join("config.resolved.toml"),
        (None, false) => anyhow::bail!("--config is required for a new run"),
    };
    Ok(pica::config::load_config(&path, &args.overrides)?)
}

fn run_capture(run: &Path) -> anyhow::Result<PathBuf> {
    let p = run.join("run.json");
    let bytes = std::fs::read(&p).with_context(|| format!("{}: cannot read", p.display()))?;
    let info: pica::train::trainer::RunInfo = serde_json::from_slice(&bytes)
        .with_context(|| format!("{}: not a run.json", p.display()))?;
    Ok(info.capture)
}

pub fn train(args: TrainArgs) -> anyhow::Result<()> {
    let config = resolve_config(&args)?;
    let capture = match (&args.capture, args.resume) {
        (Some(c), _) => c.clone(),
        (None, true) => run_capture(&args.out)?,
        (None, false) => anyhow::bail!("--capture is required for a new run"),
    };
    if config.runtime.threads > 0 {
        let _ = rayon::ThreadPoolBuilder::new()
            .num_threads(config.runtime.threads)
            .build_global();
    }
    let mut trainer = Trainer::new(config, &capture, &args.out, args.resume)?;
    eprintln!(
        "training {} Gaussians on {} frames × {} cameras ({} held out) → {}",
        trainer.avatar.gaussian_count(),
        trainer.capture.frames().len(),
        trainer.capture.split().train.len(),
        trainer.capture.split().test.len(),
        args.out.display()
    );
    trainer.run(true)?;
    if args.eval {
        drop(trainer);
        eval(EvalArgs {
            run: args.out.clone(),
            capture: Some(capture),
            protocol: None,
            frame_step: None,
            no_lpips: false,
            images: None,
            held_out_of: None,
            out: None,
            cloth: Vec::new(),
            material: "default".into(),
            gnn: None,
            pin_top: 0.01,
            pin_rule: pica::cloth::pins::PinRule::HeightBand,
            settle_frames: 0,
            overrides: Vec::new(),
            motion_outputs: false,
        })?;
    }
    Ok(())
}

/// The `--cloth` drivers of `pica eval` (the solver steps at the held-out motion's frame rate).
fn eval_drivers(args: &EvalArgs) -> anyhow::Result<Vec<pica::animate::ClothDrive>> {
    let material = super::animate::material_arg(&args.material)?;
    if args.gnn.is_some() && !args.cloth.iter().any(|c| c == "gnn") {
        anyhow::bail!("--gnn is only used with --cloth gnn");
    }
    args.cloth
        .iter()
        .map(|c| {
            let mode: pica::animate::ClothMode =
                c.parse().with_context(|| format!("--cloth {c}"))?;
            super::animate::cloth_drive(
                mode,
                material,
                args.gnn.as_deref(),
                30.0,
                (args.pin_top, args.pin_rule),
                args.settle_frames,
                &args.overrides,
            )
        })
        .collect()
}

pub fn eval(args: EvalArgs) -> anyhow::Result<()> {
    let loaded = load_run(&args.run, args.capture.as_deref())?;
    let options = EvalOptions {
        protocol: args.protocol.map(|p| match p {
            ProtocolArg::Gs3d => Protocol::Gs3d,
            ProtocolArg::Actorshq => Protocol::Actorshq,
        }),
        frame_step: args.frame_step,
        images: args.images,
        held_out_of: args.held_out_of,
        out: args.out.clone(),
        lpips: args.no_lpips.then_some(false),
        drivers: eval_drivers(&args)?,
        motion_outputs: args.motion_outputs,
    };
    let result = evaluate_run(&args.run, &loaded, &options)?;
    print!("{}", pica::train::run::markdown(&result));
    let html = report::write_report(&args.run, Some(&result), "")?;
    eprintln!("report: {}", html.display());
    Ok(())
}

#[derive(Debug, Args)]
pub struct AblateArgs {
    /// Ablation spec: a base config and named variants (configs/ablation.toml).
    #[arg(long, default_value = "configs/ablation.toml")]
    pub spec: PathBuf,
    /// Capture folder every variant trains on.
    #[arg(long)]
    pub capture: PathBuf,
    /// Output folder: one run per variant, ablation.md and ablation.json.
    #[arg(long)]
    pub out: PathBuf,
    /// Overrides applied to every variant, e.g. --set train.iterations=1000.
    #[arg(long = "set")]
    pub overrides: Vec<String>,
}

pub fn ablate(args: AblateArgs) -> anyhow::Result<()> {
    let rows =
        pica::train::ablate::run_ablation(&args.spec, &args.capture, &args.out, &args.overrides)?;
    let md = args.out.join("ablation.md");
    print!(
        "{}",
        std::fs::read_to_string(&md).with_context(|| format!("{}: cannot read", md.display()))?
    );
    eprintln!("{} variants → {}", rows.len(), md.display());
    Ok(())
}
