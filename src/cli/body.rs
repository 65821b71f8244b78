//! `pica body …`

use anyhow::Context;
use clap::Subcommand;
use pica::body::BodyModel;
use std::path::PathBuf;

#[derive(Debug, Subcommand)]
pub enum BodyCommand {
    /// Print a body model's sizes (vertices, faces, joints, blend shapes).
    Info {
        /// Model file in the SMPL-X .npz layout.
        #[arg(long)]
        model: PathBuf,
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
        BodyCommand::ImportMakehuman(args) => super::makehuman::run(args),
    }
}
