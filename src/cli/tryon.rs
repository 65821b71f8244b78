//! `pica tryon --avatar A --garment B --out DIR` (each a run folder or a portable avatar file):
//! avatar A wearing avatar B's garment (PICA's virtual try-on; the library's `pica::tryon`),
//! fitted to A's body, rendered in a motion or as a turntable of the rest pose, with a
//! side-by-side image A | B | A wearing B's garment.

use super::animate::{
    MotionScale, Shot, Timings, cloth_drive, material_arg, motion_poses, parse_size, render_frames,
    write_objs,
};
use super::source::AvatarSource;
use anyhow::{Context, bail};
use clap::Args;
use pica::animate::output::{orbit_camera, rgb8, write_gif};
use pica::animate::{Animation, ClothMode, animate};
use pica::avatar::Avatar;
use pica::body::BodyParams;
use pica::geometry::Mesh;
use pica::train::eval::tensor_image;
use pica::tryon::{FitReport, TryOnConfig, dress, inside_fraction};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(Debug, Args)]
pub struct TryOnArgs {
    /// The wearer: a trained run (`pica train --out RUN`) or a portable avatar file (`pica
    /// avatar export`) whose body is kept.
    #[arg(long)]
    pub avatar: PathBuf,
    /// The run or avatar file whose clothing layer (mesh, Gaussians, colour MLP) is put on the
    /// wearer (e.g. the shipped assets/avatars/top.avatar.npz).
    #[arg(long)]
    pub garment: PathBuf,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
    /// A motion for the wearer (as `pica animate --motion`: a procedural kind or a file). Without
    /// one: a turntable of the rest pose.
    #[arg(long)]
    pub motion: Option<String>,
    /// Frames: the motion's first N (a procedural motion's length, default 90), or the
    /// turntable's (default 36).
    #[arg(long)]
    pub frames: Option<usize>,
    /// A procedural motion's amplitude (multiplier of every joint angle, in (0, 1.25]; 1.25
    /// keeps the deepest squat inside the joint limits) and speed (multiplier of every cycle's
    /// frequency, in (0, 4]). Default 1 each.
    #[arg(long)]
    pub amplitude: Option<f64>,
    #[arg(long)]
    pub speed: Option<f64>,
    /// What moves the garment in a motion: solver, gnn or lbs (default solver; the turntable is
    /// always lbs: the body does not move).
    #[arg(long)]
    pub cloth: Option<String>,
    /// The garment's material (as `pica animate --material`).
    #[arg(long, default_value = "default")]
    pub material: String,
    /// The cloth GNN for --cloth gnn (default the shipped model).
    #[arg(long)]
    pub gnn: Option<PathBuf>,
    /// The view: a camera of the wearer's capture by name, or "orbit" (default; the only view
    /// of a wearer given as an avatar file).
    #[arg(long, default_value = "orbit")]
    pub camera: String,
    /// Image size of the orbit camera and the side-by-side panels, WxH.
    #[arg(long, default_value = "256x256")]
    pub size: String,
    /// Clearance the fit leaves between the garment and the wearer's body, m.
    #[arg(long, default_value_t = 0.004)]
    pub margin: f32,
    /// Jacobi smoothing steps of the transfer displacement over the garment (0 = none; see
    /// `pica::tryon`: it evens out jumps across body creases but shrinks widening on curved
    /// garments).
    #[arg(long, default_value_t = 0)]
    pub smoothing: usize,
    /// Keep the untrained look of the wearer's body under its own garment (by default those
    /// faces take the look of the nearest visible body face).
    #[arg(long)]
    pub no_inpaint: bool,
    /// The pinned waistband's width for the solver and the GNN, m (as `pica animate --pin-top`).
    #[arg(long, default_value_t = 0.01)]
    pub pin_top: f64,
    /// Which vertices are pinned (as `pica animate --pin-rule`).
    #[arg(long, default_value = "height-band")]
    pub pin_rule: pica::cloth::pins::PinRule,
    /// Also write each frame's Gaussians as a 3DGS PLY (ply/NNNN.ply).
    #[arg(long)]
    pub ply: bool,
    /// Also write each frame's body and garment meshes (obj/).
    #[arg(long)]
    pub obj: bool,
    /// No GIF (PNG frames only).
    #[arg(long)]
    pub no_gif: bool,
    /// Solver overrides, e.g. --set solver.substeps=2.
    #[arg(long = "set")]
    pub overrides: Vec<String>,
}

impl TryOnArgs {
    /// The arguments `pica tryon` parses from `args` (the first is the command's name), with
    /// clap's defaults for every option not given: for callers inside the binary (the demo).
    pub fn from_cli<'a>(
        args: impl IntoIterator<Item = &'a std::ffi::OsStr>,
    ) -> anyhow::Result<Self> {
        use clap::{Args, FromArgMatches};
        let matches = Self::augment_args(clap::Command::new("tryon")).try_get_matches_from(args)?;
        Ok(Self::from_arg_matches(&matches)?)
    }
}

/// Per-frame clothing-inside-body figures of the animation.
#[derive(Serialize)]
struct MotionReport {
    frames: usize,
    fps: f64,
    cloth: &'static str,
    /// Fraction of garment vertices inside the wearer's posed body, per frame.
    inside: Vec<f64>,
    inside_max: f64,
    inside_mean: f64,
    unconverged_frames: Vec<usize>,
}

#[derive(Serialize)]
struct Report<'a> {
    avatar: &'a Path,
    garment: &'a Path,
    margin: f32,
    fit: &'a FitReport,
    /// Mean colours of the side-by-side panels (rest pose, front view).
    colours: &'a Colours,
    motion: Option<&'a str>,
    animation: MotionReport,
    timings: &'a Timings,
}

pub fn run(args: TryOnArgs) -> anyhow::Result<()> {
    let clock = Instant::now();
    let (width, height) = parse_size(&args.size)?;
    let mode: ClothMode = match (&args.cloth, &args.motion) {
        (Some(c), Some(_)) => c.parse().context("--cloth")?,
        (None, Some(_)) => ClothMode::Solver,
        (Some(c), None) if c != "lbs" => {
            bail!("--cloth {c}: the turntable (no --motion) does not move the body; use --motion")
        }
        (_, None) => ClothMode::Lbs,
    };
    if args.gnn.is_some() && mode != ClothMode::Gnn {
        bail!("--gnn is only used with --cloth gnn");
    }
    let material = material_arg(&args.material)?;
    let wearer = AvatarSource::load(&args.avatar, None, "the wearer (--avatar)")?;
    let wearer_body = &wearer.body;
    let source = AvatarSource::load(&args.garment, None, "the garment (--garment)")?;
    if source.avatar.clothing.is_none() {
        bail!(
            "--garment {}: this avatar has no clothing layer (trained with data.clothing = \"none\"); \
             the garment must come from a double-layer avatar",
            args.garment.display()
        );
    }
    let config = TryOnConfig {
        margin: args.margin,
        smoothing: args.smoothing,
        inpaint: !args.no_inpaint,
        ..TryOnConfig::default()
    };
    eprintln!(
        "fitting the garment of {} to {}…",
        args.garment.display(),
        args.avatar.display()
    );
    let fitted = dress(&wearer.avatar, wearer_body, &source.avatar, &config)
        .context("fitting the garment to the wearer")?;
    let fit = &fitted.report;
    eprintln!(
        "garment: {} vertices, moved {:.1} mm on average by the transfer; inside the wearer's body \
         {:.2}% after the transfer, {:.2}% after {} resolve iterations",
        fit.garment_vertices,
        1e3 * fit.transfer_mean,
        100.0 * fit.inside_after_transfer,
        100.0 * fit.inside_after_resolve,
        fit.resolve_iterations
    );
    pica::io::create_dir(&args.out)?;
    pica::geometry::write_mesh_obj(&args.out.join("garment.obj"), &fitted.garment)?;
    let joints = wearer.avatar.body_tensors().joint_count();
    let rest = BodyParams::rest(joints);
    let background = wearer.background;
    let colours = write_side_by_side(
        &args.out.join("side_by_side.png"),
        [&wearer.avatar, &source.avatar, &fitted.avatar],
        &rest,
        (width, height),
        background,
    )?;

    let (poses, fps) = match &args.motion {
        Some(m) => motion_poses(
            m,
            args.frames,
            MotionScale {
                amplitude: args.amplitude,
                speed: args.speed,
            },
            wearer_body,
        )?,
        None => {
            if args.amplitude.is_some() || args.speed.is_some() {
                bail!(
                    "--amplitude and --speed scale a procedural --motion; the turntable has none"
                );
            }
            let n = args.frames.unwrap_or(36);
            if n == 0 {
                bail!("--frames 0: nothing to render");
            }
            (vec![rest.clone(); n], 12.0)
        }
    };
    let camera = wearer.camera(&args.camera)?;
    let drive = cloth_drive(
        mode,
        material,
        args.gnn.as_deref(),
        fps,
        (args.pin_top, args.pin_rule),
        0,
        &args.overrides,
    )?;
    let load_seconds = clock.elapsed().as_secs_f64();
    eprintln!(
        "animating {} frames ({}), the garment by {}…",
        poses.len(),
        args.motion
            .as_deref()
            .unwrap_or("turntable of the rest pose"),
        mode.name()
    );
    let bar = pica::train::progress::bar(poses.len() as u64, "animate");
    let animation = animate(&fitted.avatar, &poses, &drive, |_, f| {
        if let Some(r) = &f.report {
            bar.set_message(r.summary());
        }
        bar.inc(1);
    })?;
    bar.finish_and_clear();
    let inside = inside_per_frame(&animation)?;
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
        camera: camera.as_ref(),
        size: (width, height),
        background,
    };
    let images = render_frames(&shot, &fitted.avatar, &animation, &poses, &mut timings)?;
    let write_clock = Instant::now();
    if !args.no_gif {
        write_gif(&args.out.join("animation.gif"), &images, fps)?;
    }
    if args.obj {
        write_objs(&args.out.join("obj"), &animation)?;
    }
    timings.write_seconds += write_clock.elapsed().as_secs_f64();
    timings.total_seconds = clock.elapsed().as_secs_f64();
    let animated = timings.lbs_seconds + timings.cloth_seconds + timings.render_seconds;
    timings.animation_fps = poses.len() as f64 / animated.max(1e-9);
    let inside_max = inside.iter().copied().fold(0.0, f64::max);
    let inside_mean = inside.iter().sum::<f64>() / inside.len().max(1) as f64;
    let report = Report {
        avatar: &args.avatar,
        garment: &args.garment,
        margin: args.margin,
        fit,
        colours: &colours,
        motion: args.motion.as_deref(),
        animation: MotionReport {
            frames: poses.len(),
            fps,
            cloth: mode.name(),
            inside,
            inside_max,
            inside_mean,
            unconverged_frames: animation.unconverged.clone(),
        },
        timings: &timings,
    };
    pica::io::write_atomic(
        &args.out.join("tryon.json"),
        &serde_json::to_vec_pretty(&report)?,
    )?;
    if inside_max > 0.01 {
        eprintln!(
            "warning: up to {:.2}% of the garment's vertices are inside the wearer's body in a frame \
             (mean {:.2}%); see tryon.json",
            100.0 * inside_max,
            100.0 * inside_mean
        );
    }
    println!(
        "wrote {} frames, side_by_side.png, garment.obj and tryon.json to {} (garment inside the body: \
         at most {:.2}% of its vertices in a frame)",
        poses.len(),
        args.out.display(),
        100.0 * inside_max
    );
    Ok(())
}

/// The fraction of garment vertices inside the posed body, per animated frame.
fn inside_per_frame(animation: &Animation) -> anyhow::Result<Vec<f64>> {
    let faces: Vec<[u32; 3]> = animation
        .body_faces
        .iter()
        .map(|f| f.map(|v| v as u32))
        .collect();
    animation
        .frames
        .iter()
        .map(|f| {
            let Some(cloth) = &f.clothing else {
                return Ok(0.0);
            };
            let body = Mesh::new(f.body.clone(), faces.clone())?;
            Ok(inside_fraction(cloth, &body)?)
        })
        .collect()
}

/// Mean linear RGB of the rendered clothing (label > ½) and body (label ≤ ½, alpha > ½) pixels
/// of one panel (`None` where a region has no pixel).
#[derive(Serialize, Clone, Copy, Debug)]
struct PanelColours {
    clothing: Option<[f32; 3]>,
    clothing_pixels: usize,
    body: Option<[f32; 3]>,
    body_pixels: usize,
}

/// The panels' colours: does the garment look like B's, and the rest like A's?
#[derive(Serialize, Debug)]
struct Colours {
    wearer: PanelColours,
    garment_source: PanelColours,
    tried_on: PanelColours,
    /// Largest channel difference of the tried-on garment's mean colour from B's garment's.
    garment_difference: Option<f32>,
    /// Largest channel difference of the tried-on body's mean colour from A's body's.
    body_difference: Option<f32>,
}

fn panel_colours(rgb: &[f32], alpha: &[f32], label: &[f32]) -> PanelColours {
    let (mut cloth, mut body) = (([0f64; 3], 0usize), ([0f64; 3], 0usize));
    for (i, (&a, &l)) in alpha.iter().zip(label).enumerate() {
        let acc = if l > 0.5 {
            &mut cloth
        } else if a > 0.5 {
            &mut body
        } else {
            continue;
        };
        for c in 0..3 {
            acc.0[c] += rgb[3 * i + c] as f64;
        }
        acc.1 += 1;
    }
    let mean = |(sum, n): ([f64; 3], usize)| (n > 0).then(|| sum.map(|v| (v / n as f64) as f32));
    PanelColours {
        clothing: mean(cloth),
        clothing_pixels: cloth.1,
        body: mean(body),
        body_pixels: body.1,
    }
}

fn max_difference(a: Option<[f32; 3]>, b: Option<[f32; 3]>) -> Option<f32> {
    let (a, b) = (a?, b?);
    Some((0..3).map(|c| (a[c] - b[c]).abs()).fold(0.0, f32::max))
}

/// `A | B | A wearing B's garment`, each in `pose`, from the front of A, side by side; returns
/// the panels' region colours.
fn write_side_by_side(
    path: &Path,
    avatars: [&Avatar; 3],
    pose: &BodyParams,
    (width, height): (u32, u32),
    background: [f32; 3],
) -> anyhow::Result<Colours> {
    let mut sheet = image::RgbImage::new(3 * width, height);
    // One camera for the three, on the wearer's body, so sizes compare.
    let body = avatars[0].posed_meshes_for(pose)?.body;
    let (lo, hi) = body.bounds().context("an avatar with an empty body mesh")?;
    let camera = orbit_camera(0.5 * (lo + hi), 2.2, 0.2, 0.0, 0.8, width, height)?;
    let mut colours = Vec::with_capacity(3);
    for (k, avatar) in avatars.iter().enumerate() {
        let r = avatar.render_pose(pose, &camera, background)?;
        let host = |t: burn::tensor::Tensor<2>| -> anyhow::Result<Vec<f32>> {
            t.into_data()
                .try_into_vec_as::<f32>()
                .map_err(|e| anyhow::anyhow!("reading a render back: {e:?}"))
        };
        let rgb = r
            .rgb
            .clone()
            .into_data()
            .try_into_vec_as::<f32>()
            .map_err(|e| anyhow::anyhow!("reading a render back: {e:?}"))?;
        colours.push(panel_colours(&rgb, &host(r.alpha)?, &host(r.label)?));
        let panel = rgb8(&tensor_image(r.rgb)?)?;
        image::imageops::replace(&mut sheet, &panel, (k as u32 * width) as i64, 0);
    }
    let mut bytes = Vec::new();
    sheet
        .write_to(
            &mut std::io::Cursor::new(&mut bytes),
            image::ImageFormat::Png,
        )
        .with_context(|| format!("encoding {}", path.display()))?;
    pica::io::write_atomic(path, &bytes)?;
    let [wearer, garment_source, tried_on] = [colours[0], colours[1], colours[2]];
    Ok(Colours {
        garment_difference: max_difference(tried_on.clothing, garment_source.clothing),
        body_difference: max_difference(tried_on.body, wearer.body),
        wearer,
        garment_source,
        tried_on,
    })
}
