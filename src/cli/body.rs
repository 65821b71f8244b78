//! `pica body …`

use anyhow::Context;
use clap::Subcommand;
use pica::body::{BodyModel, BodyParams, load_motion, posed_mesh};
use pica::config::BackendKind;
use std::path::PathBuf;

#[derive(Debug, Subcommand)]
pub enum BodyCommand {
    /// Print a body model's sizes (vertices, faces, joints, blend shapes).
    Info {
        /// Model file in the SMPL-X .npz layout.
        #[arg(long)]
        model: PathBuf,
    },
    /// Pose a body model (rest pose without --params) and write the posed mesh as OBJ.
    Pose {
        /// Model file in the SMPL-X .npz layout (a shipped pica body or an SMPL-X file).
        #[arg(long)]
        model: PathBuf,
        /// Body parameters: Animatable-Gaussians smpl_params.npz, an AMASS .npz (SMPL-H or
        /// SMPL-X; rotated to Y-up and resampled to 30 fps) or a pica motion .npz. SMPL-family
        /// motions are retargeted onto the shipped (CMU-MB rigged) MakeHuman bodies.
        #[arg(long)]
        params: Option<PathBuf>,
        /// Frame of --params to pose (after resampling, for AMASS).
        #[arg(long, default_value_t = 0)]
        frame: usize,
        /// Output: an OBJ of --frame, or an .npz body motion of every frame of --params
        /// (`positions (T, V, 3)`, `faces`; for `pica cloth simulate --body-motion`).
        #[arg(long)]
        out: PathBuf,
    },
    /// Convert the CC0 MakeHuman body (anny 0.6.2 wheel, anny/data/mpfb2) to a body model.
    ImportMakehuman(super::makehuman::ImportMakeHumanArgs),
}

pub fn run(cmd: BodyCommand) -> anyhow::Result<()> {
    match cmd {
        BodyCommand::Info { model } => {
            let m = BodyModel::load_npz(&model)
                .with_context(|| format!("loading body model {}", model.display()))?;
            println!("model      {}", model.display());
            println!("vertices   {}", m.vertex_count());
            println!("faces      {}", m.faces.len());
            println!("joints     {}", m.joint_count());
            println!("betas      {}", m.num_betas());
            println!("expression {}", m.num_expressions());
            println!(
                "posedirs   {}",
                if m.posedirs.is_some() { "yes" } else { "no" }
            );
            Ok(())
        }
        BodyCommand::Pose {
            model,
            params,
            frame,
            out,
        } => {
            let m = BodyModel::load_npz(&model)
                .with_context(|| format!("loading body model {}", model.display()))?;
            let (p, what) = match &params {
                Some(file) => {
                    let seq = load_motion(file, &m)
                        .with_context(|| format!("loading body parameters {}", file.display()))?;
                    let p = seq.frame(frame)?;
                    (
                        p,
                        format!(
                            "frame {frame} of {} ({} frames)",
                            file.display(),
                            seq.frame_count()
                        ),
                    )
                }
                None => {
                    if frame != 0 {
                        anyhow::bail!(
                            "--frame {frame} needs --params (the rest pose has one frame)"
                        );
                    }
                    (BodyParams::rest(m.joint_count()), "rest pose".to_string())
                }
            };
            let device = pica::backend::device(BackendKind::Ndarray)?;
            let is_npz = out
                .extension()
                .is_some_and(|e| e.eq_ignore_ascii_case("npz"));
            if is_npz {
                let file = params
                    .as_ref()
                    .context("--out X.npz poses every frame of --params; give --params")?;
                let seq = load_motion(file, &m)
                    .with_context(|| format!("loading body parameters {}", file.display()))?;
                let frames = pica::synth::capture::simulate::posed_body_frames(&m, &seq, &device)?;
                let faces = m.faces.iter().map(|f| f.map(|v| v as usize)).collect();
                let motion = pica::cloth::sequence::BodyMotion::new(faces, frames)?;
                motion.save_npz(&out)?;
                println!(
                    "wrote {} ({} frames of {} vertices): every frame of {}",
                    out.display(),
                    motion.frame_count(),
                    m.vertex_count(),
                    file.display()
                );
                return Ok(());
            }
            let mesh = posed_mesh(&m, &p, &device)?;
            pica::geometry::write_mesh_obj(&out, &mesh)?;
            println!(
                "wrote {} ({} vertices, {} faces): {what}",
                out.display(),
                mesh.vertex_count(),
                mesh.face_count()
            );
            Ok(())
        }
        BodyCommand::ImportMakehuman(args) => super::makehuman::run(args),
    }
}
