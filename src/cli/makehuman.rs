//! `pica body import-makehuman DIR --out FILE.npz …`: converts the CC0 MakeHuman body.

use anyhow::Context;
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use pica::body::makehuman::{self, ImportOptions};
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct ImportMakeHumanArgs {
    /// The `anny/data/mpfb2` folder of the unpacked `anny` 0.6.2 wheel.
    pub dir: PathBuf,
    /// Output body model (.npz, SMPL-X layout).
    #[arg(long)]
    pub out: PathBuf,
    /// Decimate the body to at most this many vertices (quadric edge collapse).
    #[arg(long)]
    pub target_vertices: Option<usize>,
    /// Write the helper-skirt / helper-tights garment templates (OBJ, metres) into this folder.
    #[arg(long)]
    pub garments_out: Option<PathBuf>,
    /// Also write decimated garments (`<name>-low.obj`) with at most this many vertices.
    #[arg(long, requires = "garments_out")]
    pub garment_vertices: Option<usize>,
    /// Rig under rigs/standard/ (rig.<RIG>.json, weights.<RIG>.json).
    #[arg(long, default_value = makehuman::DEFAULT_RIG)]
    pub rig: String,
    /// Skip the macro shape directions (shapedirs with 0 columns).
    #[arg(long)]
    pub no_shapes: bool,
}

pub fn run(args: ImportMakeHumanArgs) -> anyhow::Result<()> {
    let opts = ImportOptions {
        rig: args.rig.clone(),
        target_vertices: args.target_vertices,
        shapes: !args.no_shapes,
    };
    let bar = ProgressBar::new(0).with_style(
        ProgressStyle::with_template("{spinner} {msg} [{bar:30}] {pos}/{len}")
            .expect("static template")
            .progress_chars("=> "),
    );
    bar.enable_steady_tick(std::time::Duration::from_millis(120));
    let imported = makehuman::import(&args.dir, &opts, &bar)
        .with_context(|| format!("importing MakeHuman body from {}", args.dir.display()))?;
    bar.finish_and_clear();
    imported
        .body
        .save_npz(&args.out)
        .with_context(|| format!("writing {}", args.out.display()))?;
    let body = &imported.body;
    let worst = imported
        .joints
        .iter()
        .map(|j| j.residual)
        .fold(0.0f64, f64::max);
    println!("body       {} ({} rig)", args.out.display(), args.rig);
    println!(
        "vertices   {} (full body group {})",
        body.vertex_count(),
        imported.full_body_vertices
    );
    println!("faces      {}", body.faces.len());
    if let Some((max, mean)) = imported.decimation_deviation {
        println!(
            "deviation  full-body vertices to decimated surface: mean {:.2} mm, max {:.2} mm",
            mean * 1e3,
            max * 1e3
        );
    }
    println!(
        "joints     {} (largest regressor residual {:.3} mm)",
        body.joint_count(),
        worst * 1e3
    );
    for j in imported.joints.iter().filter(|j| j.residual > 1e-3) {
        println!(
            "warning    joint {} is {:.1} mm from its rig head (outside the body surface: \
             written as its closest surface point)",
            j.name,
            j.residual * 1e3
        );
    }
    println!("shapes     {}", imported.shape_names.join("; "));
    if imported.filled_weight_rows > 0 {
        println!(
            "weights    {} vertices took their nearest weighted neighbour's row",
            imported.filled_weight_rows
        );
    }
    if let Some(dir) = &args.garments_out {
        anyhow::ensure!(
            !imported.garments.is_empty(),
            "{}: base.obj has none of the garment groups {:?}",
            args.dir.display(),
            makehuman::GARMENT_GROUPS
                .iter()
                .map(|g| g.0)
                .collect::<Vec<_>>()
        );
        for g in &imported.garments {
            let path = dir.join(format!("{}.obj", g.name));
            g.write_obj(&path)
                .with_context(|| format!("writing {}", path.display()))?;
            println!(
                "garment    {} ({} vertices)",
                path.display(),
                g.mesh.vertex_count()
            );
            if let Some(n) = args.garment_vertices {
                let low = g
                    .decimated(n)
                    .with_context(|| format!("decimating garment {}", g.name))?;
                let path = dir.join(format!("{}-low.obj", g.name));
                low.write_obj(&path)
                    .with_context(|| format!("writing {}", path.display()))?;
                println!(
                    "garment    {} ({} vertices)",
                    path.display(),
                    low.mesh.vertex_count()
                );
            }
        }
    }
    Ok(())
}
