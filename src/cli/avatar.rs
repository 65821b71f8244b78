//! `pica avatar …`: build pieces of the avatar outside training.

use anyhow::Context;
use clap::{Args, Subcommand};
use pica::avatar::clothing_cut::{ClothingCut, cut_clothing_with_progress};
use pica::avatar::template::{compare_with_ground_truth, reconstruct_template_with_progress};
use pica::body::BodyModel;
use pica::train::config::TrainConfig;
use pica::train::data::{body_model_path, fit_sequence, open_capture, select_frames};
use std::path::{Path, PathBuf};

#[derive(Debug, Subcommand)]
pub enum AvatarCommand {
    /// Cut the clothing template from the full-body mesh by voting the capture's cloth masks
    /// over views (PICA §3.1); writes the OBJ (canonical space) and prints the vote statistics.
    Cut(CutArgs),
    /// Reconstruct the clothed template of one frame (visual hull of the masks, PICA §3.1 for
    /// loose garments), bring it to canonical space and cut the clothing on it; writes
    /// template.obj, template_posed.obj, clothing.obj and report.json into --out.
    Template(TemplateArgs),
    /// Write a trained run as one portable avatar file (.npz: body model, poses, clothing
    /// template, config and weights; no capture needed), for `pica tryon --avatar/--garment
    /// FILE` and `pica animate --run FILE`.
    Export(ExportArgs),
}

#[derive(Debug, Args)]
pub struct ExportArgs {
    /// The trained run folder (`pica train --out RUN`).
    #[arg(long)]
    pub run: PathBuf,
    /// Its capture, when it has moved since training (default: the one in RUN/run.json).
    #[arg(long)]
    pub capture: Option<PathBuf>,
    /// The avatar file to write (.npz).
    #[arg(long)]
    pub out: PathBuf,
}

#[derive(Debug, Args)]
pub struct TemplateArgs {
    /// Capture folder with masks/, cloth_masks/ and smpl_params.npz (e.g. from `pica synth`).
    #[arg(long)]
    pub capture: PathBuf,
    /// Frame to reconstruct (capture numbering); default `data.template.frame`, else the first.
    #[arg(long)]
    pub frame: Option<u32>,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
    /// Training config whose `[data]` (frames, scale, body_model, `[data.template]`) is used;
    /// default: the built-in defaults.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Also measure against the synthetic capture's ground truth (`ground_truth/cloth.npz`,
    /// `garment_rest.obj`) and add the figures to report.json as `ground_truth`.
    #[arg(long)]
    pub compare_ground_truth: bool,
    /// Config overrides `key.path=value`, e.g. `data.template.voxel_size=0.008`.
    #[arg(long = "set")]
    pub set: Vec<String>,
}

#[derive(Debug, Args)]
pub struct CutArgs {
    /// Capture folder with cloth_masks/ and smpl_params.npz (e.g. from `pica synth`).
    #[arg(long)]
    pub capture: PathBuf,
    /// Output OBJ.
    #[arg(long)]
    pub out: PathBuf,
    /// Training config whose `[data]` (frames, scale, body_model, `[data.cut]`) is used;
    /// default: the built-in defaults.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Also write per-body-vertex votes as CSV: `body_vertex,seen,cloth,fraction,clothing_vertex`
    /// (`clothing_vertex` = the vertex's index in the OBJ, −1 when not cut).
    #[arg(long)]
    pub votes: Option<PathBuf>,
    /// Config overrides `key.path=value`, e.g. `data.cut.threshold=0.6`.
    #[arg(long = "set")]
    pub set: Vec<String>,
}

pub fn run(cmd: AvatarCommand) -> anyhow::Result<()> {
    match cmd {
        AvatarCommand::Cut(args) => cut(args),
        AvatarCommand::Template(args) => template(args),
        AvatarCommand::Export(args) => export(args),
    }
}

fn export(args: ExportArgs) -> anyhow::Result<()> {
    let loaded = pica::train::run::load_run(&args.run, args.capture.as_deref())
        .with_context(|| format!("loading the run {}", args.run.display()))?;
    let info = pica::train::run::export_avatar(&args.run, &loaded, &args.out)
        .with_context(|| format!("writing the avatar file {}", args.out.display()))?;
    let bytes = std::fs::metadata(&args.out).map(|m| m.len()).unwrap_or(0);
    println!(
        "wrote {} ({:.1} MB): {} body + {} clothing Gaussians, {} iterations, read back and checked",
        args.out.display(),
        bytes as f64 / 1e6,
        info.body_gaussians,
        info.clothing_gaussians,
        info.iterations
    );
    Ok(())
}

fn cut(args: CutArgs) -> anyhow::Result<()> {
    let mut config: TrainConfig = match &args.config {
        Some(path) => pica::config::load_config(path, &args.set)?,
        None => pica::config::parse_config(Path::new("--set"), "", &args.set)?,
    };
    // Every camera votes (no held-out split outside training).
    config.data.train_views = 0;
    let capture = open_capture(&args.capture, &config.data)?;
    let body = BodyModel::load_npz(body_model_path(&capture, &config.data))?;
    let seq = capture
        .body()
        .context("the capture has no smpl_params.npz")?;
    let poses = fit_sequence(&select_frames(seq, capture.frames())?, &body)?;
    let progress = indicatif::ProgressBar::new(0).with_message("voting views");
    let cut = cut_clothing_with_progress(&body, &poses, &capture, &config.data.cut, &progress)?;
    pica::geometry::write_mesh_obj(&args.out, &cut.mesh)?;
    if let Some(path) = &args.votes {
        pica::io::write_atomic(path, votes_csv(&cut).as_bytes())?;
        println!("wrote {}", path.display());
    }
    print_stats(&cut, body.vertex_count(), &args.out);
    Ok(())
}

fn template(args: TemplateArgs) -> anyhow::Result<()> {
    let mut config: TrainConfig = match &args.config {
        Some(path) => pica::config::load_config(path, &args.set)?,
        None => pica::config::parse_config(Path::new("--set"), "", &args.set)?,
    };
    // Every camera carves and votes (no held-out split outside training).
    config.data.train_views = 0;
    if args.frame.is_some() {
        config.data.template.frame = args.frame;
    }
    let capture = open_capture(&args.capture, &config.data)?;
    let body = BodyModel::load_npz(body_model_path(&capture, &config.data))?;
    let seq = capture
        .body()
        .context("the capture has no smpl_params.npz")?;
    let poses = fit_sequence(&select_frames(seq, capture.frames())?, &body)?;
    let progress = indicatif::ProgressBar::new(0).with_style(
        indicatif::ProgressStyle::with_template("{msg:40} {bar:30} {pos}/{len} {elapsed}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let template = reconstruct_template_with_progress(
        &body,
        &poses,
        &capture,
        &config.data.template,
        &progress,
    )?;
    pica::io::create_dir(&args.out)?;
    pica::geometry::write_mesh_obj(&args.out.join("template.obj"), &template.canonical)?;
    pica::geometry::write_mesh_obj(&args.out.join("template_posed.obj"), &template.posed)?;
    pica::geometry::write_mesh_obj(&args.out.join("clothing.obj"), &template.clothing.mesh)?;
    let mut report = serde_json::to_value(&template.report)?;
    if args.compare_ground_truth {
        let gt = compare_with_ground_truth(&capture, &template)?;
        println!(
            "ground truth (frame {}): template -> body+garment {:.2} cm, seen body+garment -> \
             template {:.2} cm; clothing.obj <-> garment_rest.obj {:.2} / {:.2} cm; posed cut \
             <-> draped garment {:.2} / {:.2} cm, seen garment -> posed cut {:.2} cm ({:.0}% of \
             it seen; drape vs rest {:.2} / {:.2} cm)",
            gt.frame,
            gt.template_to_truth_mean * 100.0,
            gt.visible_truth_to_template_mean * 100.0,
            gt.clothing_vs_garment_rest.a_to_b_mean * 100.0,
            gt.clothing_vs_garment_rest.b_to_a_mean * 100.0,
            gt.posed_clothing_vs_draped_garment.a_to_b_mean * 100.0,
            gt.posed_clothing_vs_draped_garment.b_to_a_mean * 100.0,
            gt.seen_garment_to_posed_clothing_mean * 100.0,
            gt.seen_garment_fraction * 100.0,
            gt.draped_vs_rest.a_to_b_mean * 100.0,
            gt.draped_vs_rest.b_to_a_mean * 100.0,
        );
        report["ground_truth"] = serde_json::to_value(&gt)?;
    }
    let text = serde_json::to_string_pretty(&report)?;
    pica::io::write_atomic(&args.out.join("report.json"), text.as_bytes())?;
    pica::config::save_resolved(&config, &args.out)?;
    let r = &template.report;
    for warning in &r.warnings {
        eprintln!("warning: {warning}");
    }
    println!(
        "frame {}: visual hull of {} views at {} m voxels ({:?} grid): {} marching faces, \
         template {} vertices / {} faces; clothing {} vertices / {} faces (voted by {} views); \
         {:.1} s",
        r.frame,
        r.views.len(),
        r.voxel_size,
        r.grid_dims,
        r.marching_faces,
        r.template_vertices,
        r.template_faces,
        r.clothing_vertices,
        r.clothing_faces,
        r.cut_views,
        r.timings.total
    );
    if let Some(refine) = &r.refine {
        println!(
            "photometric refinement: {} levels, {} vertices moved over 2 mm, mean |offset| {:.2} \
             cm, deepest {:.2} cm in, {:.2} cm out; {:.1} s",
            refine.levels.len(),
            refine.vertices_moved,
            refine.mean_abs_total_offset * 100.0,
            refine.max_inward_total * 100.0,
            refine.max_outward_total * 100.0,
            refine.seconds
        );
    }
    println!("wrote {}", args.out.display());
    Ok(())
}

fn print_stats(cut: &ClothingCut, body_vertices: usize, out: &Path) {
    let s = &cut.stats;
    println!(
        "voted {} views of frames {:?}; {} of {body_vertices} body vertices seen often enough, \
         {} voted clothing",
        s.views, s.frames, s.vertices_seen, s.vertices_voted
    );
    println!(
        "faces: {} voted, +{} filled, +{} dilated, -{} in small components; {} component(s)",
        s.faces_voted, s.faces_filled, s.faces_dilated, s.faces_dropped, s.components
    );
    let mut histogram = [0usize; 5];
    for v in cut.votes.iter().filter(|v| v.seen > 0) {
        histogram[((v.fraction() * 5.0) as usize).min(4)] += 1;
    }
    println!("cloth-vote fraction of seen vertices (0-0.2 … 0.8-1): {histogram:?}");
    println!(
        "wrote {} ({} vertices, {} faces)",
        out.display(),
        cut.mesh.vertex_count(),
        cut.mesh.face_count()
    );
}

/// The `--votes` CSV (one row per body vertex).
fn votes_csv(cut: &ClothingCut) -> String {
    let mut index = vec![-1i64; cut.votes.len()];
    for (i, &v) in cut.body_vertex.iter().enumerate() {
        index[v as usize] = i as i64;
    }
    let mut csv = String::from("body_vertex,seen,cloth,fraction,clothing_vertex\n");
    for (v, votes) in cut.votes.iter().enumerate() {
        csv += &format!(
            "{v},{},{},{:.4},{}\n",
            votes.seen,
            votes.cloth,
            votes.fraction(),
            index[v]
        );
    }
    csv
}
