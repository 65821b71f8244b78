//! `pica synth …`: synthetic captures with ground truth (`pica synth --config C --out DIR`) and
//! procedural motions (`pica synth motion …`).

use anyhow::Context;
use clap::{Args, Subcommand};
use pica::body::BodyModel;
use pica::config::BackendKind;
use pica::synth::capture::{SynthConfig, generate as generate_capture};
use pica::synth::motion::limits::check_joint_limits;
use pica::synth::motion::preview::write_previews;
use pica::synth::motion::smpl_params::write_smpl_params;
use pica::synth::motion::{DEFAULT_EASE_FRAMES, DEFAULT_FPS, MotionKind, MotionSpec, generate};
use std::path::PathBuf;

/// `pica synth [--config C] --out DIR [--set k=v] [--seed N]` makes a synthetic capture;
/// `pica synth motion …` makes a procedural motion only.
#[derive(Debug, Args)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct SynthCommand {
    #[command(subcommand)]
    command: Option<SynthSubcommand>,
    #[command(flatten)]
    capture: CaptureArgs,
}

/// Arguments of the capture generator.
#[derive(Debug, Args)]
pub struct CaptureArgs {
    /// Generator config (TOML); default: the embedded configs/synth-demo.toml.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Output folder (ActorsHQ layout plus ground_truth/).
    #[arg(long, required = true)]
    out: Option<PathBuf>,
    /// Config overrides, e.g. --set cameras.count=12.
    #[arg(long = "set")]
    overrides: Vec<String>,
    /// Seed of the body-parameter noise (overrides runtime.seed).
    #[arg(long)]
    seed: Option<u64>,
    /// No progress bars.
    #[arg(long)]
    quiet: bool,
    /// Replace a capture already in --out (without it, pica refuses to write over one).
    #[arg(long)]
    force: bool,
}

#[derive(Debug, Subcommand)]
pub enum SynthSubcommand {
    /// Procedural body motion on a model's skeleton (walk, arm swing, twist, squat, turn, and
    /// the training / held-out presets), written as a pica motion .npz and/or smpl_params.npz.
    Motion(MotionArgs),
}

#[derive(Debug, Args)]
pub struct MotionArgs {
    /// Body model with named joints (MakeHuman cmu_mb or SMPL-X names).
    #[arg(long)]
    model: PathBuf,
    /// walk | arms | twist | squat | turn | train (walk + arm swing) | heldout (squat + twist + turn).
    #[arg(long, value_parser = parse_kind)]
    kind: MotionKind,
    /// Number of frames.
    #[arg(long, default_value_t = 60)]
    frames: usize,
    /// Frames per second.
    #[arg(long, default_value_t = DEFAULT_FPS)]
    fps: f64,
    /// Amplitude multiplier of every joint angle (0, 1.25].
    #[arg(long, default_value_t = 1.0)]
    amplitude: f64,
    /// Speed multiplier of every cycle (0, 4].
    #[arg(long, default_value_t = 1.0)]
    speed: f64,
    /// Ease-in from the rest pose over this many frames.
    #[arg(long, default_value_t = DEFAULT_EASE_FRAMES)]
    ease_frames: usize,
    /// Walk on the spot instead of travelling forward.
    #[arg(long)]
    in_place: bool,
    /// Output pica motion .npz.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Output in Animatable Gaussians' smpl_params.npz layout.
    #[arg(long)]
    smpl_params: Option<PathBuf>,
    /// Write preview PNGs (front and side camera) of a few frames into this folder.
    #[arg(long)]
    preview: Option<PathBuf>,
    /// How many frames to preview (evenly spaced, first and last included).
    #[arg(long, default_value_t = 4)]
    preview_frames: usize,
    /// Preview image size in pixels (square).
    #[arg(long, default_value_t = 256)]
    preview_size: u32,
}

fn parse_kind(s: &str) -> Result<MotionKind, String> {
    s.parse().map_err(|e: pica::Error| e.to_string())
}

pub fn run(cmd: SynthCommand) -> anyhow::Result<()> {
    match cmd.command {
        Some(SynthSubcommand::Motion(args)) => motion(args),
        None => capture(cmd.capture),
    }
}

fn capture(a: CaptureArgs) -> anyhow::Result<()> {
    let out = a.out.context("--out DIR is required")?;
    let existing = out.join(pica::capture::layout::CALIBRATION_FILE);
    if existing.exists() && !a.force {
        anyhow::bail!(
            "{}: --out already holds a capture; choose a new folder or pass --force to replace it",
            existing.display()
        );
    }
    let mut config = SynthConfig::load(a.config.as_deref(), &a.overrides)?;
    if let Some(seed) = a.seed {
        config.runtime.seed = seed;
    }
    let r = generate_capture(&config, &out, !a.quiet)
        .with_context(|| format!("generating the synthetic capture in {}", out.display()))?;
    println!(
        "wrote {}: body {} faces, garment {} vertices ({} pinned), {} cameras at {:.2} m",
        out.display(),
        r.body_faces,
        r.garment_vertices,
        r.pinned_vertices,
        r.train.cameras.len(),
        r.camera_distance
    );
    for (name, s) in [("training", &r.train), ("held-out", &r.heldout)] {
        println!(
            "{name:>9}: {} ({} frames, {} cameras, {} images); cloth vertices within 1 mm of the body {:.2}%, deepest {:.1} mm; body vertices through the cloth {:.2}% mean, {:.2}% worst frame; {:.1} Newton iterations/frame, {} unconverged",
            s.motion,
            s.frames,
            s.cameras.len(),
            s.images,
            100.0 * s.penetration.mean_cloth_vertex_fraction,
            1e3 * s.penetration.max_cloth_depth,
            100.0 * s.penetration.mean_body_vertex_fraction,
            100.0 * s.penetration.max_body_vertex_fraction,
            s.newton_iterations_per_frame,
            s.unconverged_frames
        );
    }
    let t = &r.timings;
    println!(
        "time: {:.1} s (subject {:.1}, motion+LBS {:.1}, cloth {:.1}, render+write {:.1})",
        t.total, t.subject, t.motion_and_lbs, t.cloth, t.render_and_write
    );
    Ok(())
}

fn motion(a: MotionArgs) -> anyhow::Result<()> {
    if a.out.is_none() && a.smpl_params.is_none() && a.preview.is_none() {
        anyhow::bail!("nothing to write: give --out, --smpl-params and/or --preview");
    }
    let model = BodyModel::load_npz(&a.model)
        .with_context(|| format!("loading body model {}", a.model.display()))?;
    let spec = MotionSpec {
        kind: a.kind,
        frames: a.frames,
        fps: a.fps,
        amplitude: a.amplitude,
        speed: a.speed,
        ease_frames: a.ease_frames,
        in_place: a.in_place,
    };
    let seq = generate(&model, &spec)
        .with_context(|| format!("making a {} motion on {}", a.kind.name(), a.model.display()))?;
    check_joint_limits(&model, &seq).context("the motion leaves the joint limits")?;
    if let Some(out) = &a.out {
        seq.save_npz(out)?;
        println!(
            "wrote {} ({} frames, {} fps)",
            out.display(),
            seq.frame_count(),
            spec.fps
        );
    }
    if let Some(out) = &a.smpl_params {
        write_smpl_params(out, &model, &seq)?;
        println!("wrote {} (smpl_params layout)", out.display());
    }
    if let Some(dir) = &a.preview {
        let device = pica::backend::device(BackendKind::Ndarray)?;
        let bar = indicatif::ProgressBar::new(0).with_message("rendering previews");
        let files = write_previews(
            &model,
            &seq,
            dir,
            a.preview_frames,
            a.preview_size,
            &device,
            &bar,
        )?;
        println!("wrote {} preview images to {}", files.len(), dir.display());
    }
    Ok(())
}
