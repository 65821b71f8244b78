//! `pica animate RUN --motion M --out DIR`: a trained avatar in a new motion, the clothing driven
//! by physics (PICA §3.4; the library's `pica::animate`), rendered to PNG frames and a GIF.

use anyhow::{Context, bail};
use clap::Args;
use pica::animate::output::{orbit_camera, rgb8, write_gif};
use pica::animate::{Animation, ClothDrive, ClothMode, animate, animation_solver};
use pica::body::{
    BodyModel, BodyParams, BodySequence, MotionFormat, detect_format, load_motion, load_smpl_params,
};
use pica::capture::Camera;
use pica::cloth::Material;
use pica::cloth::solver::{SolverConfig, SolverTable};
use pica::export::gaussian_cloud::GaussianCloud;
use pica::geometry::Mesh;
use pica::synth::motion::{MotionKind, MotionSpec, generate};
use pica::train::data::fit_sequence;
use pica::train::eval::tensor_image;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(Debug, Args)]
pub struct AnimateArgs {
    /// The trained run folder (`pica train --out RUN`) or a portable avatar file (`pica avatar
    /// export`).
    pub run: PathBuf,
    /// The motion: a procedural kind (walk, arms, twist, squat, turn, train, heldout) or a file
    /// of body parameters (AMASS .npz, Animatable Gaussians smpl_params.npz, pica motion .npz).
    /// A synthetic capture's held-out motion is CAPTURE/ground_truth/heldout/smpl_params.npz.
    #[arg(long)]
    pub motion: String,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
    /// Frames: a procedural motion's length (default 90); a file's first N frames.
    #[arg(long)]
    pub frames: Option<usize>,
    /// A procedural motion's amplitude (multiplier of every joint angle, in (0, 1.25]; 1.25
    /// keeps the deepest squat inside the joint limits) and speed (multiplier of every cycle's
    /// frequency, in (0, 4]). Default 1 each.
    #[arg(long)]
    pub amplitude: Option<f64>,
    #[arg(long)]
    pub speed: Option<f64>,
    /// What moves the clothing: solver (the implicit cloth solver), gnn (the cloth GNN), lbs
    /// (LBS plus the non-rigid deformer, as in training).
    #[arg(long, default_value = "solver")]
    pub cloth: String,
    /// The garment's material: "default", a JSON file with a `material` object (pica cloth
    /// fit's fit.json) or "density,mu,lambda,bending".
    #[arg(long, default_value = "default")]
    pub material: String,
    /// The cloth GNN for --cloth gnn (.bpk; default the shipped assets/cloth/gnn-cpu.bpk).
    #[arg(long)]
    pub gnn: Option<PathBuf>,
    /// The view: a camera of the run's capture by name (default its first), or "orbit" (one
    /// turn around the body over the animation).
    #[arg(long)]
    pub camera: Option<String>,
    /// Image size of the orbit camera, WxH.
    #[arg(long, default_value = "256x256")]
    pub size: String,
    /// The capture (default: the run's).
    #[arg(long)]
    pub capture: Option<PathBuf>,
    /// The waistband pinned to its LBS pose: the canonical garment's vertices within this height
    /// of its highest, or with --pin-rule top-loop within this distance of its top boundary
    /// loop, m.
    #[arg(long, default_value_t = 0.01)]
    pub pin_top: f64,
    /// Which vertices are pinned: "height-band" (within --pin-top of the garment's highest),
    /// "top-loop" (its top boundary loop and the vertices within --pin-top of it) or "waist"
    /// (the top loop when it is skinned to the pelvis, as a skirt's waist is; else the height
    /// band, as for a top's neckline).
    #[arg(long, default_value = "height-band")]
    pub pin_rule: pica::cloth::pins::PinRule,
    /// Driver steps with the body held at the first frame before the motion. The default 0 starts
    /// the motion from the reconstruction itself (PICA's G_0); settling lets the already-draped
    /// reconstruction sag again and swing (on the A-line skirt 10 steps doubled the distance to
    /// the ground truth over the first frames).
    #[arg(long, default_value_t = 0)]
    pub settle_frames: usize,
    /// Also write each frame's Gaussians as a 3DGS PLY (ply/NNNN.ply; colours baked for the view).
    #[arg(long)]
    pub ply: bool,
    /// Also write each frame's body and clothing meshes (obj/body_NNNN.obj, obj/clothing_NNNN.obj).
    #[arg(long)]
    pub obj: bool,
    /// No GIF (PNG frames only).
    #[arg(long)]
    pub no_gif: bool,
    /// Solver overrides, e.g. --set solver.substeps=2 (the `[solver]` keys of
    /// configs/cloth.toml; fps is the motion's).
    #[arg(long = "set")]
    pub overrides: Vec<String>,
}

#[derive(Serialize, Default)]
pub(super) struct Timings {
    pub frames: usize,
    pub load_seconds: f64,
    pub lbs_seconds: f64,
    pub cloth_seconds: f64,
    pub render_seconds: f64,
    pub write_seconds: f64,
    pub total_seconds: f64,
    /// Frames per second of LBS + cloth + render (the animation itself, without file output).
    pub animation_fps: f64,
}

#[derive(Serialize)]
struct Report<'a> {
    run: &'a Path,
    motion: &'a str,
    cloth: &'a str,
    material: Material,
    frames: usize,
    fps: f64,
    camera: &'a str,
    pinned: usize,
    settle_frames: usize,
    /// Solver frames that ended above the Newton tolerance.
    unconverged_frames: &'a [usize],
    start: &'a [pica::cloth::driver::DriverReport],
    steps: Vec<&'a pica::cloth::driver::DriverReport>,
}

pub(super) fn parse_size(text: &str) -> anyhow::Result<(u32, u32)> {
    let bad = || anyhow::anyhow!("--size {text:?}: expected WIDTHxHEIGHT, e.g. 256x256");
    let (w, h) = text.split_once('x').ok_or_else(bad)?;
    let w: u32 = w.trim().parse().map_err(|_| bad())?;
    let h: u32 = h.trim().parse().map_err(|_| bad())?;
    if w == 0 || h == 0 || w > 8192 || h > 8192 {
        bail!("--size {text:?}: each side must be in 1..=8192");
    }
    Ok((w, h))
}

/// The poses of `motion` (a procedural kind or a file, `--motion`) for `body`, its first
/// `frames` (`--frames`), and its frame rate.
/// A procedural motion's `--amplitude` and `--speed` (default 1 each).
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct MotionScale {
    pub amplitude: Option<f64>,
    pub speed: Option<f64>,
}

pub(super) fn motion_poses(
    motion: &str,
    frames: Option<usize>,
    scale: MotionScale,
    body: &BodyModel,
) -> anyhow::Result<(Vec<BodyParams>, f64)> {
    if frames == Some(0) {
        bail!("--frames 0: nothing to animate");
    }
    let seq = match motion.parse::<MotionKind>() {
        Ok(kind) => {
            let mut spec = MotionSpec::new(kind, frames.unwrap_or(90));
            let multiplier = |flag: &str, value: Option<f64>, max: f64, default: f64| match value {
                Some(v) if !(v > 0.0 && v <= max) => {
                    bail!("{flag} {v}: expected a multiplier in (0, {max}]")
                }
                Some(v) => Ok(v),
                None => Ok(default),
            };
            spec.amplitude = multiplier(
                "--amplitude",
                scale.amplitude,
                pica::synth::motion::MAX_AMPLITUDE,
                spec.amplitude,
            )?;
            spec.speed = multiplier(
                "--speed",
                scale.speed,
                pica::synth::motion::MAX_SPEED,
                spec.speed,
            )?;
            generate(body, &spec).with_context(|| format!("--motion {motion}"))?
        }
        Err(_) if scale.amplitude.is_some() || scale.speed.is_some() => {
            bail!(
                "--amplitude and --speed apply to a procedural motion ({}), not to the file {motion}",
                MotionKind::ALL.map(|k| k.name()).join(", ")
            );
        }
        Err(_) => {
            let path = Path::new(motion);
            if !path.exists() {
                bail!(
                    "--motion {}: neither a motion kind ({}) nor an existing file",
                    motion,
                    MotionKind::ALL.map(|k| k.name()).join(", ")
                );
            }
            // smpl_params.npz as the capture reader reads it (what the avatar trained on:
            // `fit_sequence` maps SMPL-X onto the body model); AMASS and pica files retargeted.
            let load = || -> pica::Result<BodySequence> {
                match detect_format(path)? {
                    MotionFormat::SmplParams => load_smpl_params(path),
                    _ => load_motion(path, body),
                }
            };
            let seq = load().with_context(|| format!("loading the motion {}", path.display()))?;
            fit_sequence(&seq, body)
                .with_context(|| format!("fitting the motion {} to the body", path.display()))?
        }
    };
    let fps = seq.fps().unwrap_or(30.0);
    let mut poses = seq.frames();
    if let Some(n) = frames {
        if n > poses.len() {
            bail!(
                "--frames {n}: the motion {motion} has {} frames",
                poses.len()
            );
        }
        poses.truncate(n);
    }
    if poses.is_empty() {
        bail!("--motion {motion}: the motion has no frames");
    }
    Ok((poses, fps))
}

/// `--camera NAME`: a camera of `capture`, or `None` for "orbit".
pub(super) fn view_camera(
    capture: &pica::capture::Capture,
    name: &str,
) -> anyhow::Result<Option<Camera>> {
    if name == "orbit" {
        return Ok(None);
    }
    let i = capture.camera_position(name).with_context(|| {
        format!(
            "--camera {name}: not a camera of the capture (its cameras: {}…) nor \"orbit\"",
            capture
                .cameras()
                .iter()
                .take(4)
                .map(|c| c.name.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        )
    })?;
    Ok(Some(capture.cameras()[i].camera))
}

/// The cloth driver `mode` with its settings: the solver at the motion's `fps`, the GNN from
/// `gnn` (default the shipped model); LBS ignores the rest.
#[allow(clippy::too_many_arguments)]
pub(super) fn cloth_drive(
    mode: ClothMode,
    material: Material,
    gnn: Option<&Path>,
    fps: f64,
    pins: (f64, pica::cloth::pins::PinRule),
    settle_frames: usize,
    overrides: &[String],
) -> anyhow::Result<ClothDrive> {
    let (pin_top, pin_rule) = pins;
    if let Some(o) = overrides
        .iter()
        .find(|o| !o.trim_start().starts_with("solver."))
    {
        bail!("--set {o}: only solver.KEY=VALUE overrides apply here");
    }
    let solver = SolverTable::overridden(animation_solver(fps), overrides, Path::new("--set"))?;
    if !(pin_top.is_finite() && pin_top >= 0.0) {
        bail!("--pin-top {pin_top}: expected a height ≥ 0 in metres");
    }
    let gnn = match mode {
        ClothMode::Gnn => {
            let shipped = super::cloth::shipped_gnn();
            let path = gnn.unwrap_or(&shipped);
            let device = pica::backend::device(pica::config::BackendKind::Ndarray)?;
            Some(
                pica::cloth::gnn::checkpoint::load_model(path, None, &device)
                    .with_context(|| format!("loading the cloth GNN {}", path.display()))?,
            )
        }
        _ => None,
    };
    Ok(ClothDrive {
        mode,
        material,
        solver: SolverConfig { fps, ..solver },
        gnn,
        pin_top,
        pin_rule,
        settle_frames: if mode == ClothMode::Lbs {
            0
        } else {
            settle_frames
        },
    })
}

/// `--material`: "default", a JSON file or four numbers.
pub(super) fn material_arg(text: &str) -> anyhow::Result<Material> {
    if text == "default" {
        Ok(Material::default())
    } else {
        super::cloth::parse_material(text)
    }
}

pub fn run(args: AnimateArgs) -> anyhow::Result<()> {
    let clock = Instant::now();
    let mode: ClothMode = args.cloth.parse().context("--cloth")?;
    let (width, height) = parse_size(&args.size)?;
    let material = if args.material == "default" {
        Material::default()
    } else {
        super::cloth::parse_material(&args.material)?
    };
    if !(args.pin_top.is_finite() && args.pin_top >= 0.0) {
        bail!(
            "--pin-top {}: expected a height ≥ 0 in metres",
            args.pin_top
        );
    }
    if args.gnn.is_some() && mode != ClothMode::Gnn {
        bail!("--gnn is only used with --cloth gnn");
    }
    let loaded =
        super::source::AvatarSource::load(&args.run, args.capture.as_deref(), "the avatar")?;
    let body = &loaded.body;
    let scale = MotionScale {
        amplitude: args.amplitude,
        speed: args.speed,
    };
    let (poses, fps) = motion_poses(&args.motion, args.frames, scale, body)?;
    let camera_name = args
        .camera
        .clone()
        .unwrap_or_else(|| loaded.default_camera_name());
    let fixed_camera = loaded.camera(&camera_name)?;
    let drive = cloth_drive(
        mode,
        material,
        args.gnn.as_deref(),
        fps,
        (args.pin_top, args.pin_rule),
        args.settle_frames,
        &args.overrides,
    )?;
    let load_seconds = clock.elapsed().as_secs_f64();

    eprintln!(
        "animating {} frames of {} ({} fps), clothing by {}…",
        poses.len(),
        args.motion,
        fps,
        mode.name()
    );
    let bar = pica::train::progress::bar(poses.len() as u64, "animate");
    let animation = animate(&loaded.avatar, &poses, &drive, |_, f| {
        if let Some(r) = &f.report {
            bar.set_message(r.summary());
        }
        bar.inc(1);
    })?;
    bar.finish_and_clear();
    // Only now: a driver that fails (no clothing layer, a diverging frame) leaves no output.
    pica::io::create_dir(&args.out)?;

    let mut timings = Timings {
        frames: poses.len(),
        load_seconds,
        lbs_seconds: animation.frames.iter().map(|f| f.lbs_seconds).sum(),
        cloth_seconds: animation.frames.iter().map(|f| f.cloth_seconds).sum(),
        ..Timings::default()
    };
    let shot = Shot {
        out: &args.out,
        ply: args.ply,
        camera: fixed_camera.as_ref(),
        size: (width, height),
        background: loaded.background,
    };
    let images = render_frames(&shot, &loaded.avatar, &animation, &poses, &mut timings)?;
    let write_clock = Instant::now();
    if !args.no_gif {
        write_gif(&args.out.join("animation.gif"), &images, fps)?;
    }
    if let Some(seq) = animation.cloth_sequence(fps) {
        seq.save_npz(&args.out.join("sequence.npz"))?;
    }
    if args.obj {
        write_objs(&args.out.join("obj"), &animation)?;
    }
    let report = Report {
        run: &args.run,
        motion: &args.motion,
        cloth: mode.name(),
        material,
        frames: poses.len(),
        fps,
        camera: &camera_name,
        pinned: animation.pinned.len(),
        settle_frames: drive.settle_frames,
        unconverged_frames: &animation.unconverged,
        start: &animation.start,
        steps: animation
            .frames
            .iter()
            .filter_map(|f| f.report.as_ref())
            .collect(),
    };
    pica::io::write_atomic(
        &args.out.join("report.json"),
        &serde_json::to_vec_pretty(&report)?,
    )?;
    timings.write_seconds += write_clock.elapsed().as_secs_f64();
    timings.total_seconds = clock.elapsed().as_secs_f64();
    let animated = timings.lbs_seconds + timings.cloth_seconds + timings.render_seconds;
    timings.animation_fps = poses.len() as f64 / animated.max(1e-9);
    pica::io::write_atomic(
        &args.out.join("timings.json"),
        &serde_json::to_vec_pretty(&timings)?,
    )?;
    if !animation.unconverged.is_empty() {
        eprintln!(
            "warning: the solver did not reach its tolerance on {} of {} frames ({:?}…); see report.json",
            animation.unconverged.len(),
            poses.len().saturating_sub(1),
            &animation.unconverged[..animation.unconverged.len().min(8)]
        );
    }
    println!(
        "wrote {} frames to {} ({}; LBS {:.1} s, cloth {:.1} s, render {:.1} s: {:.2} frames/s)",
        poses.len(),
        args.out.display(),
        if args.no_gif {
            "frames/".to_string()
        } else {
            "frames/, animation.gif".to_string()
        },
        timings.lbs_seconds,
        timings.cloth_seconds,
        timings.render_seconds,
        timings.animation_fps
    );
    Ok(())
}

/// Where and how [`render_frames`] renders.
pub(super) struct Shot<'a> {
    pub out: &'a Path,
    /// Also write OUT/ply/NNNN.ply.
    pub ply: bool,
    /// A fixed camera, or `None` for an orbit (one turn over the animation).
    pub camera: Option<&'a Camera>,
    /// The orbit camera's image size.
    pub size: (u32, u32),
    pub background: [f32; 3],
}

/// Renders every frame of `animation` of `avatar` (PNG into OUT/frames, PLY into OUT/ply with
/// `ply`); returns the 8-bit images for the GIF.
pub(super) fn render_frames(
    shot: &Shot,
    avatar: &pica::avatar::Avatar,
    animation: &Animation,
    poses: &[BodyParams],
    timings: &mut Timings,
) -> anyhow::Result<Vec<image::RgbImage>> {
    let (width, height) = shot.size;
    let fixed_camera = shot.camera;
    let frames_dir = shot.out.join("frames");
    pica::io::create_dir(&frames_dir)?;
    if shot.ply {
        pica::io::create_dir(&shot.out.join("ply"))?;
    }
    let n = animation.frames.len();
    let bar = pica::train::progress::bar(n as u64, "render ");
    let mut images = Vec::with_capacity(n);
    // The orbit circles the first frame's body centre at 2.2 m.
    let target = {
        let b = &animation.frames[0].body;
        let (lo, hi) = b.iter().fold(
            (
                glam::Vec3::splat(f32::INFINITY),
                glam::Vec3::splat(f32::NEG_INFINITY),
            ),
            |(lo, hi), p| (lo.min(*p), hi.max(*p)),
        );
        0.5 * (lo + hi)
    };
    for (t, frame) in animation.frames.iter().enumerate() {
        let camera = match fixed_camera {
            Some(c) => *c,
            None => orbit_camera(
                target,
                2.2,
                0.2,
                std::f32::consts::TAU * t as f32 / n as f32,
                0.8,
                width,
                height,
            )?,
        };
        let clothing = match animation.mode {
            ClothMode::Lbs => None,
            _ => frame.clothing.as_deref(),
        };
        let clock = Instant::now();
        let r = avatar.render_pose_with_clothing(&poses[t], clothing, &camera, shot.background)?;
        let image = rgb8(&tensor_image(r.rgb)?)?;
        timings.render_seconds += clock.elapsed().as_secs_f64();
        let clock = Instant::now();
        let path = frames_dir.join(format!("{t:04}.png"));
        let mut bytes = Vec::new();
        image
            .write_to(
                &mut std::io::Cursor::new(&mut bytes),
                image::ImageFormat::Png,
            )
            .with_context(|| format!("encoding {}", path.display()))?;
        pica::io::write_atomic(&path, &bytes)?;
        if shot.ply {
            let g = avatar.pose_gaussians(&poses[t], clothing, &camera)?;
            let rgb = g.features.clone().narrow(1, 0, 3);
            let cloud =
                GaussianCloud::from_baked_tensors(g.means, g.scales, g.quats, g.opacities, rgb)?;
            pica::export::write_gaussian_ply(
                shot.out.join("ply").join(format!("{t:04}.ply")),
                &cloud,
            )?;
        }
        timings.write_seconds += clock.elapsed().as_secs_f64();
        images.push(image);
        bar.inc(1);
    }
    bar.finish_and_clear();
    Ok(images)
}

pub(super) fn write_objs(dir: &Path, animation: &Animation) -> anyhow::Result<()> {
    pica::io::create_dir(dir)?;
    let faces32 =
        |f: &[[usize; 3]]| -> Vec<[u32; 3]> { f.iter().map(|t| t.map(|v| v as u32)).collect() };
    let body_faces = faces32(&animation.body_faces);
    let cloth_faces = faces32(&animation.clothing_faces);
    for (t, f) in animation.frames.iter().enumerate() {
        let body = Mesh::new(f.body.clone(), body_faces.clone())?;
        pica::geometry::write_mesh_obj(&dir.join(format!("body_{t:04}.obj")), &body)?;
        if let Some(c) = &f.clothing {
            let cloth = Mesh::new(c.clone(), cloth_faces.clone())?;
            pica::geometry::write_mesh_obj(&dir.join(format!("clothing_{t:04}.obj")), &cloth)?;
        }
    }
    Ok(())
}
