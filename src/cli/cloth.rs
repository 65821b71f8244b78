//! `pica cloth …`: the implicit cloth solver on built-in scenes or a garment on a body motion
//! (`simulate`), and HOOD's physics metrics of a sequence (`eval`).

use anyhow::{Context, bail};
use clap::{Args, Subcommand, ValueEnum};
use glam::DVec3;
use indicatif::{ProgressBar, ProgressStyle};
use pica::cloth::Material;
use pica::cloth::driver::{BodyFrame, ClothDriver, DriverReport};
use pica::cloth::energy::BendingRest;
use pica::cloth::eval::{EvalConfig, EvalSequence, evaluate};
use pica::cloth::gnn::{GnnDriver, GnnFileConfig};
use pica::cloth::scene::{self, Scene};
use pica::cloth::sequence::{BodyMotion, ClothSequence, read_obj};
use pica::cloth::solver::closest::{BodySurface, face_normal};
use pica::cloth::solver::{BodyStep, ClothModel, ClothSimConfig, ClothSimulator};
use serde::Serialize;
use std::path::{Path, PathBuf};

#[derive(Debug, Subcommand)]
pub enum ClothCommand {
    /// Simulate a garment (implicit-Euler solver or the cloth GNN) and write the sequence.
    Simulate(SimulateArgs),
    /// HOOD's physics metrics of a cloth sequence: per-frame energy terms, total, gradient norm
    /// of the incremental potential, penetration fraction (ε = 1 mm); prints a table, writes JSON.
    Eval(EvalArgs),
    /// The cloth GNN: self-supervised training (`train`) and one-step quality against the
    /// implicit solver (`eval`).
    #[command(subcommand)]
    Gnn(super::cloth_gnn::GnnCommand),
    /// Fit the garment material ρ (density, μ, λ, bending) to a cloth sequence by the implicit
    /// solver's teacher-forced one-step prediction; writes fit.json, loss.png, landscape.png.
    Fit(super::cloth_fit::FitArgs),
}

/// Built-in scenes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum SceneKind {
    /// A 0.5 m square cloth pinned at its corners, sagging under gravity.
    Square,
    /// A cone skirt pinned to a swaying, twisting, tilting capsule.
    Skirt,
}

/// What moves the cloth.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum DriverKind {
    /// The implicit-Euler solver (projected Newton on HOOD's incremental potential).
    Solver,
    /// The HOOD cloth GNN (`--gnn MODEL`), with HOOD's inference warm start.
    Gnn,
}

#[derive(Debug, Args)]
pub struct SimulateArgs {
    /// What moves the cloth.
    #[arg(long, value_enum, default_value = "solver")]
    pub driver: DriverKind,
    /// The GNN model for --driver gnn: a pica .bpk (config and normalisers inside) or a HOOD
    /// .pth checkpoint (default: the shipped CPU model, assets/cloth/gnn-cpu.bpk).
    #[arg(long)]
    pub gnn: Option<PathBuf>,
    /// A GNN config ([model] table, e.g. configs/gnn.toml) for a .pth checkpoint (default:
    /// widths inferred from the checkpoint, HOOD postcvpr's schedule).
    #[arg(long)]
    pub gnn_config: Option<PathBuf>,
    /// A built-in scene instead of --garment/--body-motion.
    #[arg(long, value_enum, conflicts_with_all = ["garment", "body_motion"])]
    pub scene: Option<SceneKind>,
    /// Garment mesh (OBJ); its shape is the rest state and the initial state.
    #[arg(long, required_unless_present = "scene")]
    pub garment: Option<PathBuf>,
    /// Body motion .npz: `positions` (T, Vb, 3) + `faces` (Fb, 3), outward-wound; a body model
    /// .npz (`v_template`, `f`) is a static body held for --frames.
    #[arg(long)]
    pub body_motion: Option<PathBuf>,
    /// Garment vertices to pin, comma-separated (0-based OBJ order). With a body they follow the
    /// body surface point closest to them in the first frame; without, they stay put.
    #[arg(long, value_delimiter = ',')]
    pub pin: Vec<usize>,
    /// Also pin every garment vertex within this height (m) of its highest vertex (a waistband).
    #[arg(long)]
    pub pin_top: Option<f64>,
    /// Material "density,mu,lambda,bending" (kg/m², Pa, Pa, N·m); overrides the config's.
    #[arg(long)]
    pub material: Option<String>,
    /// TOML config with [solver] and [material] tables.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Config overrides, e.g. --set solver.substeps=2.
    #[arg(long = "set")]
    pub overrides: Vec<String>,
    /// Frames to simulate (default: all of the body motion, or 60).
    #[arg(long)]
    pub frames: Option<usize>,
    /// Output directory (sequence.npz, report.json, config.resolved.toml).
    #[arg(long)]
    pub out: PathBuf,
    /// Also write OBJ per frame into OUT/obj.
    #[arg(long)]
    pub obj: bool,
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
    /// Another sequence of the same garment (e.g. the implicit solver's rollout on the same
    /// body motion): mean, 95th-percentile and largest vertex distance to it, per frame too.
    #[arg(long)]
    pub reference: Option<PathBuf>,
}

pub fn run(cmd: ClothCommand) -> anyhow::Result<()> {
    match cmd {
        ClothCommand::Simulate(args) => simulate(args),
        ClothCommand::Eval(args) => eval(args),
        ClothCommand::Gnn(cmd) => super::cloth_gnn::run(cmd),
        ClothCommand::Fit(args) => super::cloth_fit::run(args),
    }
}

/// The shipped CPU cloth GNN (`assets/cloth/gnn-cpu.bpk`, found from any working directory).
pub(super) fn shipped_gnn() -> PathBuf {
    pica::io::resolve_asset(Path::new(SHIPPED_GNN))
}

/// Where the shipped model lives in the source tree.
pub(super) const SHIPPED_GNN: &str = "assets/cloth/gnn-cpu.bpk";

/// The `material` object (density, lame_mu, lame_lambda, bending) of a JSON file — a
/// `pica cloth fit` fit.json or a synthetic capture's ground_truth/material.json — validated;
/// errors start with `label`.
pub(super) fn material_json(path: &Path, label: &str) -> anyhow::Result<Material> {
    let json = std::fs::read_to_string(path).with_context(|| format!("{label}: cannot read"))?;
    let value: serde_json::Value =
        serde_json::from_str(&json).with_context(|| format!("{label}: not JSON"))?;
    let m = value.get("material").with_context(|| {
        format!(
            "{label}: expected a \"material\" object with density, lame_mu, lame_lambda, bending"
        )
    })?;
    let m: Material = serde_json::from_value(m.clone())
        .with_context(|| format!("{label}: field \"material\""))?;
    m.validate().with_context(|| label.to_string())?;
    Ok(m)
}

/// `--material`: four numbers `density,mu,lambda,bending`, or a JSON file with a `material`
/// object (`pica cloth fit`'s fit.json, a synthetic capture's ground_truth/material.json).
pub(super) fn parse_material(text: &str) -> anyhow::Result<Material> {
    if text.ends_with(".json") {
        return material_json(Path::new(text), &format!("--material {text}"));
    }
    let v: Vec<f32> = text
        .split(',')
        .map(|t| t.trim().parse::<f32>())
        .collect::<Result<_, _>>()
        .with_context(|| {
            format!("--material {text:?}: expected four numbers density,mu,lambda,bending")
        })?;
    let a: [f32; 4] = v.try_into().map_err(|v: Vec<f32>| {
        anyhow::anyhow!(
            "--material {text:?}: expected four numbers density,mu,lambda,bending, got {}",
            v.len()
        )
    })?;
    Material::from_array(a).with_context(|| format!("--material {text:?}"))
}

fn load_config(args: &SimulateArgs) -> anyhow::Result<ClothSimConfig> {
    let mut config: ClothSimConfig = match &args.config {
        Some(p) => pica::config::load_config(p, &args.overrides)?,
        None => pica::config::parse_config(Path::new("<defaults>"), "", &args.overrides)?,
    };
    if let Some(m) = &args.material {
        config.material = parse_material(m)?;
    }
    Ok(config)
}

/// Pinned vertices attached to the body: the closest point on the first frame's body surface,
/// followed along its face normal at the initial signed distance.
fn pins_following_body(
    rest: &[DVec3],
    pinned: &[usize],
    body: &BodyMotion,
) -> anyhow::Result<Vec<Vec<DVec3>>> {
    let surface = BodySurface::new(&body.frames[0], &body.faces).context("indexing the body")?;
    let attach: Vec<Option<(usize, [f64; 3], f64)>> = pinned
        .iter()
        .map(|&v| {
            surface
                .closest(rest[v], f64::INFINITY)
                .map(|sp| (sp.face, sp.barycentric, (rest[v] - sp.point).dot(sp.normal)))
        })
        .collect();
    Ok(body
        .frames
        .iter()
        .map(|frame| {
            pinned
                .iter()
                .zip(&attach)
                .map(|(&v, a)| match a {
                    Some((f, b, d)) => {
                        let t = body.faces[*f];
                        let p = frame[t[0]] * b[0] + frame[t[1]] * b[1] + frame[t[2]] * b[2];
                        p + face_normal(frame, t) * *d
                    }
                    None => rest[v],
                })
                .collect()
        })
        .collect())
}

fn build_scene(args: &SimulateArgs, fps: f64, frames: Option<usize>) -> anyhow::Result<Scene> {
    if let Some(kind) = args.scene {
        let frames = frames.unwrap_or(60);
        return Ok(match kind {
            SceneKind::Square => scene::pinned_square(24, 0.5, 1.0),
            SceneKind::Skirt => scene::skirt_on_capsule(frames, fps, Default::default()),
        });
    }
    let garment = args
        .garment
        .as_ref()
        .context("--garment or --scene is required")?;
    let (rest, faces) = read_obj(garment)?;
    let mut pinned = args.pin.clone();
    if let Some(band) = args.pin_top {
        if !(band.is_finite() && band >= 0.0) {
            bail!("--pin-top {band}: expected a height ≥ 0 in metres");
        }
        let top = rest.iter().map(|p| p.y).fold(f64::NEG_INFINITY, f64::max);
        pinned.extend((0..rest.len()).filter(|&v| rest[v].y >= top - band));
        pinned.sort_unstable();
        pinned.dedup();
    }
    if let Some(&bad) = pinned.iter().find(|&&p| p >= rest.len()) {
        bail!(
            "--pin {bad}: {} has {} vertices (indices 0..{})",
            garment.display(),
            rest.len(),
            rest.len()
        );
    }
    let body = match &args.body_motion {
        Some(p) => {
            let mut b = BodyMotion::load_npz(p)?;
            if b.frame_count() == 1 {
                // A static body: hold it for every frame.
                let n = frames.unwrap_or(60) + 1;
                b.frames = vec![b.frames[0].clone(); n];
            }
            Some(b)
        }
        None => None,
    };
    let pin_trajectory = match &body {
        Some(b) => Some(pins_following_body(&rest, &pinned, b)?),
        None => None,
    };
    Ok(Scene {
        name: "garment",
        rest,
        faces,
        pinned,
        pin_trajectory,
        body,
    })
}

#[derive(Serialize)]
struct RunReport<'a> {
    scene: &'a str,
    driver: &'a str,
    vertices: usize,
    faces: usize,
    /// The driver's preparation of frame 0 (the GNN's warm start), if any.
    start: Option<&'a DriverReport>,
    frames: &'a [DriverReport],
}

/// The driver `args` ask for, on `scene`.
fn make_driver(
    args: &SimulateArgs,
    config: &ClothSimConfig,
    scene: &Scene,
) -> anyhow::Result<Box<dyn ClothDriver>> {
    match args.driver {
        DriverKind::Solver => {
            if args.gnn.is_some() {
                bail!("--gnn is only used with --driver gnn");
            }
            let model = ClothModel::new(
                scene.rest.clone(),
                scene.faces.clone(),
                &config.material,
                config.solver.flat_rest_bending,
            )
            .context("preparing the garment")?;
            Ok(Box::new(ClothSimulator::new(
                model,
                config.solver.clone(),
                scene.pinned.clone(),
            )?))
        }
        DriverKind::Gnn => {
            let shipped = shipped_gnn();
            let path = args.gnn.as_ref().unwrap_or(&shipped);
            let model_config = match &args.gnn_config {
                Some(p) => {
                    let c: GnnFileConfig = pica::config::load_config(p, &[])?;
                    Some(c.model)
                }
                None => None,
            };
            let device = pica::backend::device(config.runtime.backend)?;
            let gnn = pica::cloth::gnn::checkpoint::load_model(path, model_config, &device)
                .with_context(|| format!("loading the cloth GNN {}", path.display()))?;
            let fps = 1.0 / gnn.config().regular_timestep;
            if (fps - config.solver.fps).abs() > 1e-6 * fps {
                bail!(
                    "the GNN {} steps at {fps} fps (regular_timestep {} s) but solver.fps is {}; set --set solver.fps={fps}",
                    path.display(),
                    gnn.config().regular_timestep,
                    config.solver.fps
                );
            }
            Ok(Box::new(
                GnnDriver::new(
                    gnn,
                    scene.rest.clone(),
                    &scene.faces,
                    scene.pinned.clone(),
                    config.material,
                )
                .context("preparing the garment for the GNN")?,
            ))
        }
    }
}

fn simulate(args: SimulateArgs) -> anyhow::Result<()> {
    let config = load_config(&args)?;
    if config.runtime.threads > 0 {
        // Process-wide; ignored if the pool already exists.
        let _ = rayon::ThreadPoolBuilder::new()
            .num_threads(config.runtime.threads)
            .build_global();
    }
    let fps = config.solver.fps;
    let scene = build_scene(&args, fps, args.frames)?;
    let available = scene
        .body
        .as_ref()
        .map(|b| b.frame_count().saturating_sub(1));
    let frames = match (args.frames, available) {
        (Some(n), Some(a)) if n > a => bail!(
            "--frames {n}: the body motion has {} frames, so at most {a} can be simulated",
            a + 1
        ),
        (Some(n), _) => n,
        (None, Some(a)) => a,
        (None, None) => 60,
    };
    if frames == 0 {
        bail!("nothing to simulate: 0 frames (a body motion needs at least 2 frames)");
    }
    let mut driver = make_driver(&args, &config, &scene)?;
    pica::io::create_dir(&args.out)?;
    pica::config::save_resolved(&config, &args.out)?;

    let start = driver.start(
        scene.body.as_ref().map(|b| BodyFrame {
            faces: &b.faces,
            positions: &b.frames[0],
        }),
        scene.pin_trajectory.as_ref().map(|p| p[0].as_slice()),
    )?;
    let bar = ProgressBar::new(frames as u64);
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} frames {elapsed}<{eta} {msg}")
            .expect("static progress template"),
    );
    let mut positions = vec![driver.positions().to_vec()];
    let mut reports = Vec::with_capacity(frames);
    let mut unconverged = 0;
    for f in 0..frames {
        let body = scene.body.as_ref().map(|b| BodyStep {
            faces: &b.faces,
            start: &b.frames[f],
            end: &b.frames[f + 1],
        });
        let pins = scene.pin_trajectory.as_ref().map(|p| p[f + 1].as_slice());
        let r = driver.step(body, pins)?;
        if !r.converged() {
            unconverged += 1;
        }
        bar.set_message(r.summary());
        bar.inc(1);
        tracing::info!(frame = f + 1, report = r.summary(), "frame");
        positions.push(driver.positions().to_vec());
        reports.push(r);
    }
    bar.finish();
    let body = scene.body.as_ref().map(|b| BodyMotion {
        faces: b.faces.clone(),
        frames: b.frames[..=frames].to_vec(),
    });
    let seq = ClothSequence {
        faces: scene.faces.clone(),
        frames: positions,
        material: config.material,
        fps,
        body,
        pinned: scene.pinned.clone(),
    };
    let path = seq.save_npz(&args.out.join("sequence.npz"))?;
    let report = RunReport {
        scene: scene.name,
        driver: driver.name(),
        vertices: scene.rest.len(),
        faces: scene.faces.len(),
        start: start.as_ref(),
        frames: &reports,
    };
    pica::io::write_atomic(
        &args.out.join("report.json"),
        serde_json::to_string_pretty(&report)?.as_bytes(),
    )?;
    if args.obj {
        seq.write_obj_frames(&args.out.join("obj"))?;
    }
    let secs: f64 = reports.iter().map(|r| r.seconds()).sum();
    println!("wrote {}", path.display());
    let solver: Vec<&pica::cloth::solver::FrameReport> = reports
        .iter()
        .filter_map(|r| match r {
            DriverReport::Solver(s) => Some(s),
            DriverReport::Gnn(_) => None,
        })
        .collect();
    if solver.is_empty() {
        println!(
            "{frames} frames, {} vertices, driver {}: {:.1} ms/frame",
            scene.rest.len(),
            driver.name(),
            1e3 * secs / frames as f64
        );
        return Ok(());
    }
    let iters: usize = solver.iter().flat_map(|r| &r.newton_iterations).sum();
    let worst = solver.iter().map(|r| r.gradient_norm).fold(0.0, f64::max);
    println!(
        "{frames} frames, {} vertices: {:.1} Newton iterations/frame, worst final |∇E| {worst:.2e} N (tolerance {:.1e}), {:.1} ms/frame",
        scene.rest.len(),
        iters as f64 / frames as f64,
        config.solver.tolerance,
        1e3 * secs / frames as f64
    );
    if unconverged > 0 {
        eprintln!(
            "warning: {unconverged} frame(s) did not reach the tolerance (see report.json); try more solver.max_substeps or solver.max_newton_iterations"
        );
    }
    Ok(())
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
    let mut report = evaluate(&seq, &config, |_| bar.inc(1))?;
    bar.finish_and_clear();
    if let Some(r) = &args.reference {
        let reference = EvalSequence::load_npz(r)
            .with_context(|| format!("loading the reference sequence {}", r.display()))?;
        report.reference = Some(pica::cloth::eval::sequence_distance(&seq, &reference)?);
    }
    print!("{}", report.table());
    if let Some(d) = &report.reference {
        println!(
            "distance to the reference over {} frames: mean {:.2} mm, p95 {:.2} mm, max {:.2} mm",
            d.frames,
            d.mean * 1e3,
            d.p95 * 1e3,
            d.max * 1e3
        );
    }
    let json = args
        .json
        .unwrap_or_else(|| args.sequence.with_extension("eval.json"));
    report.write_json(&json)?;
    println!("wrote {}", json.display());
    Ok(())
}
