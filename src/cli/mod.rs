//! clap subcommands. Each submodule owns one command group and stays thin.

mod animate;
mod avatar;
mod body;
mod capture;
mod cloth;
mod cloth_fit;
mod cloth_gnn;
mod demo;
mod makehuman;
mod render;
mod source;
mod synth;
mod train;
mod tryon;

use clap::{Parser, Subcommand};

/// PICA: physics-integrated clothed avatars — reconstruct, simulate, render.
#[derive(Debug, Parser)]
#[command(name = "pica", version, about)]
pub struct Cli {
    /// More log output (-v info, -vv debug, -vvv trace); RUST_LOG overrides.
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    pub verbose: u8,
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// A trained avatar in a new motion: the body by LBS, the clothing by physics (the implicit
    /// solver or the cloth GNN) or by LBS; PNG frames, a GIF, the cloth sequence, optional PLY/OBJ.
    Animate(animate::AnimateArgs),
    /// Avatar pieces outside training: `pica avatar cut` (clothing template from cloth masks),
    /// `pica avatar template` (clothed template of one frame for loose garments, and its cut).
    #[command(subcommand)]
    Avatar(avatar::AvatarCommand),
    /// Body models: inspect, pose, import the CC0 MakeHuman body.
    #[command(subcommand)]
    Body(body::BodyCommand),
    /// Capture folders (ActorsHQ layout): inspect and validate.
    #[command(subcommand)]
    Capture(capture::CaptureCommand),
    /// Cloth physics: the implicit solver or the GNN (simulate), HOOD's metrics (eval), the
    /// cloth GNN's training and one-step evaluation (gnn train|eval).
    #[command(subcommand)]
    Cloth(cloth::ClothCommand),
    /// Render a 3DGS .ply from a calibration.csv camera or a look-at camera to a PNG.
    Render(render::RenderArgs),
    /// Synthetic captures with ground truth (`pica synth --out DIR`) and procedural motions.
    Synth(synth::SynthCommand),
    /// Reconstruct a double-layer avatar from a capture (PICA stage 1), with checkpoints/resume.
    Train(train::TrainArgs),
    /// Evaluate a trained run on held-out cameras (novel views) and the held-out motion (novel
    /// poses): PSNR, SSIM, LPIPS, label IoU; writes eval.json, eval.md and an HTML report.
    Eval(train::EvalArgs),
    /// Train and evaluate every variant of an ablation spec; one table shaped like PICA Table 2.
    Ablate(train::AblateArgs),
    /// Virtual try-on: one avatar wearing another's garment, fitted to its body, in a motion or
    /// a turntable; writes frames, a GIF, side_by_side.png (A | B | A wearing B's) and tryon.json.
    Tryon(tryon::TryOnArgs),
    /// The whole pipeline with no arguments: synthesise the embedded capture, train, evaluate,
    /// write an HTML report into a fresh folder.
    Demo(demo::DemoArgs),
}

pub fn init_logging(verbose: u8) {
    let level = match verbose {
        0 => "warn",
        1 => "info",
        2 => "debug",
        _ => "trace",
    };
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(format!("pica={level}")));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .try_init();
}

pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Animate(args) => animate::run(args),
        Command::Avatar(cmd) => avatar::run(cmd),
        Command::Body(cmd) => body::run(cmd),
        Command::Capture(cmd) => capture::run(cmd),
        Command::Cloth(cmd) => cloth::run(cmd),
        Command::Render(args) => render::run(args),
        Command::Synth(cmd) => synth::run(cmd),
        Command::Train(args) => train::train(args),
        Command::Eval(args) => train::eval(args),
        Command::Ablate(args) => train::ablate(args),
        Command::Tryon(args) => tryon::run(args),
        Command::Demo(args) => demo::run(args),
    }
}
