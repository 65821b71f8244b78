//! `pica cloth fit`: the garment material ρ fitted to a cloth motion (PICA §3.4), by the
//! implicit solver's teacher-forced one-step prediction and its implicit-function-theorem
//! Jacobian.

use anyhow::{Context, bail};
use clap::{Args, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};
use pica::cloth::eval::EvalSequence;
use pica::cloth::fit::{
    FitConfig, FitParameter, OneStepData, ReconstructionReport, edge_strain, fit_material,
    motion_scale, reconstructed_motion,
};
use pica::cloth::solver::{MATERIAL_PARAMETERS, SolverConfig, SolverTable};
use pica::cloth::{MATERIAL_RANGES, Material};
use std::path::{Path, PathBuf};

/// The forward model whose one-step prediction is fitted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum FitDriver {
    /// The implicit solver's frame (gradients by the implicit function theorem).
    Solver,
}

#[derive(Debug, Args)]
pub struct FitArgs {
    /// The cloth sequence with its body: a synthetic capture's `ground_truth/cloth.npz` or a
    /// `pica cloth simulate` output (`pica cloth eval`'s layout).
    #[arg(long, required_unless_present = "run", conflicts_with = "run")]
    pub sequence: Option<PathBuf>,
    /// A trained run (`pica train`): the reconstructed clothing motion, the avatar's clothing
    /// mesh posed for each training frame, on its posed body.
    #[arg(long)]
    pub run: Option<PathBuf>,
    /// Output folder: fit.json, loss.png, landscape.png.
    #[arg(long)]
    pub out: PathBuf,
    /// The forward model.
    #[arg(long, value_enum, default_value = "solver")]
    pub driver: FitDriver,
    /// The parameters to fit, comma-separated: density, lame_mu, lame_lambda, bending
    /// (default: the config's, all four).
    #[arg(long)]
    pub fit: Option<String>,
    /// The known area density, kg/m² (a user can weigh the fabric): held fixed, which fixes
    /// the overall scale the motion leaves open.
    #[arg(long)]
    pub density: Option<f32>,
    /// The synthetic capture the sequence belongs to, whose synth.json gives the solver
    /// settings it was simulated with (default: found above the sequence when it is there);
    /// with --run, the run's capture (default: the one in RUN/run.json).
    #[arg(long)]
    pub capture: Option<PathBuf>,
    /// Fit config (e.g. configs/fit.toml; default: the built-in defaults).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Config overrides, e.g. --set fit.max_frames=16.
    #[arg(long = "set")]
    pub overrides: Vec<String>,
}

/// The capture's `config.cloth.solver` from its `synth.json`.
fn solver_of_capture(dir: &Path) -> anyhow::Result<SolverConfig> {
    let path = dir.join("synth.json");
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("{}: cannot read", path.display()))?;
    let value: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("{}: not JSON", path.display()))?;
    let solver = value
        .pointer("/config/cloth/solver")
        .with_context(|| format!("{}: no config.cloth.solver table", path.display()))?;
    let solver: SolverConfig = serde_json::from_value(solver.clone())
        .with_context(|| format!("{}: config.cloth.solver", path.display()))?;
    solver
        .check()
        .with_context(|| format!("{}: config.cloth.solver", path.display()))?;
    Ok(solver)
}

/// The capture above `sequence` (`DIR/ground_truth/cloth.npz` or
/// `DIR/heldout/ground_truth/cloth.npz`), if it has a `synth.json`.
fn capture_above(sequence: &Path) -> Option<PathBuf> {
    let gt = sequence.parent()?;
    let up = gt.parent()?;
    [up.to_path_buf(), up.parent()?.to_path_buf()]
        .into_iter()
        .find(|d| d.join("synth.json").is_file())
}

/// A synthetic capture's true material (`ground_truth/material.json`), when it has one.
fn ground_truth_material(capture: &Path) -> anyhow::Result<Option<Material>> {
    let path = capture.join("ground_truth").join("material.json");
    if !path.is_file() {
        return Ok(None);
    }
    super::cloth::material_json(&path, &path.display().to_string()).map(Some)
}

fn check_in_range(what: &str, m: &Material) -> anyhow::Result<()> {
    for ((name, v), (lo, hi)) in MATERIAL_PARAMETERS
        .iter()
        .zip(m.to_array())
        .zip(MATERIAL_RANGES)
    {
        if !(v >= lo && v <= hi) {
            bail!("{what} {name} = {v}: expected a value in HOOD's training range [{lo}, {hi}]");
        }
    }
    Ok(())
}

pub fn run(args: FitArgs) -> anyhow::Result<()> {
    let mut config: FitConfig = match &args.config {
        Some(p) => pica::config::load_config(p, &args.overrides)?,
        None => pica::config::parse_config(Path::new("<defaults>"), "", &args.overrides)?,
    };
    if let Some(list) = &args.fit {
        config.fit.parameters = list
            .split(',')
            .map(|t| {
                FitParameter::parse(t).with_context(|| {
                    format!(
                        "--fit {list:?}: {t:?} is not one of density, lame_mu, lame_lambda, bending"
                    )
                })
            })
            .collect::<anyhow::Result<_>>()?;
    }
    if let Some(d) = args.density {
        config.start.density = d;
        config
            .fit
            .parameters
            .retain(|p| *p != FitParameter::Density);
        if config.fit.parameters.is_empty() {
            bail!("--density with --fit density leaves nothing to fit");
        }
    }
    check_in_range(
        if args.density.is_some() {
            "--density / start"
        } else {
            "start material"
        },
        &config.start,
    )?;
    let mut reconstruction = None;
    let (sequence, numbers, label, capture_dir) = match (&args.sequence, &args.run) {
        (Some(path), _) => (
            EvalSequence::load_npz(path)?,
            None,
            path.display().to_string(),
            args.capture.clone().or_else(|| capture_above(path)),
        ),
        (None, Some(run)) => {
            let loaded = pica::train::run::load_run(run, args.capture.as_deref())
                .with_context(|| format!("--run {}", run.display()))?;
            let root = loaded.capture.root().to_path_buf();
            let reference = ground_truth_material(&root)?;
            let motion = reconstructed_motion(
                &loaded,
                config.fit.pin_top,
                config.fit.pin_rule,
                config.fit.rest,
                config.fit.first_frame,
                reference,
                config.fit.smooth,
            )
            .with_context(|| format!("--run {}", run.display()))?;
            let truth = root.join(pica::avatar::template::compare::GROUND_TRUTH_CLOTH);
            let synth = root.join("synth.json").is_file().then_some(root);
            let strain = edge_strain(&motion.sequence)
                .with_context(|| format!("--run {}", run.display()))?;
            let motion_here = motion_scale(&motion.sequence.cloth, Some(&motion.frame_numbers))
                .with_context(|| format!("--run {}", run.display()))?;
            let ground_truth_motion = if truth.is_file() {
                let gt = EvalSequence::load_npz(&truth)?;
                // The ground truth holds every capture frame; measure the run's frames.
                let frames: Vec<Vec<glam::DVec3>> = motion
                    .frame_numbers
                    .iter()
                    .filter_map(|&n| gt.cloth.get(n as usize).cloned())
                    .collect();
                (frames.len() == motion.frame_numbers.len())
                    .then(|| motion_scale(&frames, Some(&motion.frame_numbers)))
                    .transpose()
                    .with_context(|| truth.display().to_string())?
            } else {
                None
            };
            reconstruction = Some(ReconstructionReport {
                pinned: motion.sequence.pinned.len(),
                pin_rule: motion.pin_rule,
                rest: config.fit.rest,
                smooth: config.fit.smooth,
                strain,
                motion: motion_here,
                ground_truth_motion,
            });
            (
                motion.sequence,
                Some(motion.frame_numbers),
                format!("{} (reconstructed clothing)", run.display()),
                synth,
            )
        }
        (None, None) => bail!("give --sequence SEQ.npz or --run RUN"),
    };
    let (solver, source) = match capture_dir {
        // The capture's own settings, with any --set solver.* on top.
        Some(dir) => {
            let path = dir.join("synth.json");
            (
                SolverTable::overridden(solver_of_capture(&dir)?, &args.overrides, &path)?,
                format!("{}", path.display()),
            )
        }
        None => (
            config.solver.clone(),
            args.config
                .as_ref()
                .map_or("the built-in defaults".into(), |p| p.display().to_string()),
        ),
    };
    let mut data =
        OneStepData::new(&sequence, solver, &config.fit).with_context(|| label.clone())?;
    if let Some(numbers) = &numbers {
        data = data
            .consecutive_only(numbers)
            .with_context(|| label.clone())?;
    }
    eprintln!(
        "fitting {} on {} steps of {} ({} vertices, {} free{}), solver settings from {source}",
        config
            .fit
            .parameters
            .iter()
            .map(|p| p.name())
            .collect::<Vec<_>>()
            .join(", "),
        data.steps().len(),
        label,
        data.vertex_count(),
        data.free_vertex_count(),
        if data.has_body() {
            ", with its body"
        } else {
            ", no body"
        },
    );
    let bar = ProgressBar::new(config.fit.iterations as u64);
    bar.set_style(ProgressStyle::with_template(
        "fit {bar:40} {pos}/{len} {elapsed}<{eta} {msg}",
    )?);
    let mut report = fit_material(
        &data,
        &config,
        sequence.material.as_ref(),
        &label,
        &source,
        &bar,
    )?;
    bar.finish_and_clear();
    report.reconstruction = reconstruction;
    report.write(&args.out)?;
    pica::config::save_resolved(&config, &args.out)?;
    print!("{}", report.summary());
    println!("wrote {}", args.out.join("fit.json").display());
    Ok(())
}
