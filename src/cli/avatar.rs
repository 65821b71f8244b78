//! `pica avatar …`: build pieces of the avatar outside training.

use anyhow::Context;
use clap::{Args, Subcommand};
use pica::avatar::clothing_cut::{ClothingCut, cut_clothing_with_progress};
use pica::body::BodyModel;
use pica::train::config::TrainConfig;
use pica::train::data::{body_model_path, fit_sequence, open_capture, select_frames};
use std::path::{Path, PathBuf};

#[derive(Debug, Subcommand)]
pub enum AvatarCommand {
    /// Cut the clothing template from the full-body mesh by voting the capture's cloth masks
    /// over views (PICA §3.1); writes the OBJ (canonical space) and prints the vote statistics.
    Cut(CutArgs),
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
    }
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
