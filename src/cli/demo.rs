//! `pica demo`: the whole pipeline with no arguments — synthesise the embedded default
//! capture, train the avatar, evaluate it (novel views; novel poses with the clothing by LBS,
//! the implicit solver and the cloth GNN, each with a GIF of the held-out motion and a PLY
//! frame) and write an HTML report into a fresh folder. Rerunning with the same `--out` resumes
//! where it stopped.

use anyhow::Context;
use clap::Args;
use pica::animate::ClothMode;
use pica::cloth::Material;
use pica::synth::capture::{SynthConfig, generate};
use pica::train::config::TrainConfig;
use pica::train::run::{EvalOptions, evaluate_run, load_run};
use pica::train::{Trainer, report};
use std::path::PathBuf;

/// The embedded training configs.
pub const DEMO_TRAIN: &str = include_str!("../../configs/demo.toml");
pub const TEST_TRAIN: &str = include_str!("../../configs/test.toml");
pub const TEST_SYNTH: &str = include_str!("../../configs/synth-tiny.toml");

#[derive(Debug, Args)]
pub struct DemoArgs {
    /// Output folder (default: a fresh `pica-demo-YYYYmmdd-HHMMSS` in the current folder). An
    /// existing demo folder is resumed: finished stages are kept.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// The tiny configs of the tests (seconds instead of minutes): synth-tiny + test.toml.
    #[arg(long)]
    pub quick: bool,
    /// Overrides of the training config, e.g. --set train.iterations=200.
    #[arg(long = "set")]
    pub overrides: Vec<String>,
}

fn fresh_name() -> PathBuf {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    // Civil date from days since the epoch (Howard Hinnant's algorithm), UTC.
    let days = (secs / 86_400) as i64;
    let (h, m, s) = ((secs / 3600) % 24, (secs / 60) % 60, secs % 60);
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let mo = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(mo <= 2);
    PathBuf::from(format!("pica-demo-{y:04}{mo:02}{d:02}-{h:02}{m:02}{s:02}"))
}

pub fn run(args: DemoArgs) -> anyhow::Result<()> {
    let out = args.out.clone().unwrap_or_else(fresh_name);
    let capture = out.join("capture");
    let run = out.join("run");
    std::fs::create_dir_all(&out).with_context(|| format!("{}: cannot create", out.display()))?;

    // 1. The synthetic capture.
    if pica::synth::capture::output::report_path(&capture).exists() {
        eprintln!("[1/3] capture: reusing {}", capture.display());
    } else {
        eprintln!("[1/3] synthesising the capture into {}", capture.display());
        let synth = if args.quick {
            pica::config::parse_config::<SynthConfig>(
                std::path::Path::new("<embedded configs/synth-tiny.toml>"),
                TEST_SYNTH,
                &[],
            )?
        } else {
            SynthConfig::load(None, &[])?
        };
        generate(&synth, &capture, true)?;
    }

    // 2. Training (resumes an interrupted demo).
    let (name, text) = if args.quick {
        ("<embedded configs/test.toml>", TEST_TRAIN)
    } else {
        ("<embedded configs/demo.toml>", DEMO_TRAIN)
    };
    let config: TrainConfig =
        pica::config::parse_config(std::path::Path::new(name), text, &args.overrides)?;
    let resume = pica::train::checkpoint::latest(&run)?.is_some();
    let iterations = config.train.iterations;
    let mut trainer = Trainer::new(config, &capture, &run, resume)?;
    if trainer.state.iteration < iterations {
        eprintln!(
            "[2/3] training {} Gaussians for {iterations} iterations → {}",
            trainer.avatar.gaussian_count(),
            run.display()
        );
        trainer.run(true)?;
    } else {
        eprintln!("[2/3] training: already done ({iterations} iterations)");
    }
    drop(trainer);

    // 3. Evaluation and report: novel views, and the held-out motion with the clothing by LBS,
    // the implicit solver and the shipped cloth GNN (a GIF and a PLY frame each).
    eprintln!(
        "[3/3] evaluating on held-out cameras and the held-out motion (clothing by LBS, the \
         implicit solver and the cloth GNN)"
    );
    let loaded = load_run(&run, Some(&capture))?;
    let drivers = [ClothMode::Solver, ClothMode::Gnn]
        .into_iter()
        .map(|mode| {
            super::animate::cloth_drive(mode, Material::default(), None, 30.0, 0.01, 0, &[])
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    let options = EvalOptions {
        drivers,
        motion_outputs: true,
        ..EvalOptions::default()
    };
    let result = evaluate_run(&run, &loaded, &options)?;
    print!("{}", pica::train::run::markdown(&result));
    let intro = format!(
        "<p>Synthetic capture: <code>{}</code>; run: <code>{}</code>.</p>\n",
        capture.display(),
        run.display()
    );
    let html = report::write_report(&run, Some(&result), &intro)?;
    let top = out.join("report.html");
    let redirect = "<!doctype html><meta http-equiv=\"refresh\" content=\"0; url=run/report/index.html\">\
         <a href=\"run/report/index.html\">report</a>\n";
    pica::io::write_atomic(&top, redirect.as_bytes())?;
    eprintln!("report: {} ({})", top.display(), html.display());
    Ok(())
}
