//! `pica demo`: the whole pipeline with no arguments — synthesise the embedded default
//! capture, train the avatar, evaluate it (novel views; novel poses with the clothing by LBS,
//! the implicit solver and the cloth GNN, each with a GIF of the held-out motion and a PLY
//! frame), put a second avatar's garment on it (virtual try-on: the shipped top-wearer of
//! `assets/avatars/`, through the held-out motion by the implicit solver) and write an HTML
//! report into a fresh folder. Rerunning with the same `--out` resumes where it stopped.

use anyhow::Context;
use clap::Args;
use pica::animate::ClothMode;
use pica::cloth::Material;
use pica::synth::capture::{SynthConfig, generate};
use pica::train::config::TrainConfig;
use pica::train::run::{EvalOptions, evaluate_run, load_run};
use pica::train::{Trainer, report};
use std::path::{Path, PathBuf};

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
        eprintln!("[1/4] capture: reusing {}", capture.display());
    } else {
        eprintln!("[1/4] synthesising the capture into {}", capture.display());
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
            "[2/4] training {} Gaussians for {iterations} iterations → {}",
            trainer.avatar.gaussian_count(),
            run.display()
        );
        trainer.run(true)?;
    } else {
        eprintln!("[2/4] training: already done ({iterations} iterations)");
    }
    drop(trainer);

    // 3. Evaluation and report: novel views, and the held-out motion with the clothing by LBS,
    // the implicit solver and the shipped cloth GNN (a GIF and a PLY frame each).
    eprintln!(
        "[3/4] evaluating on held-out cameras and the held-out motion (clothing by LBS, the \
         implicit solver and the cloth GNN)"
    );
    let loaded = load_run(&run, Some(&capture))?;
    let drivers = [ClothMode::Solver, ClothMode::Gnn]
        .into_iter()
        .map(|mode| {
            super::animate::cloth_drive(
                mode,
                Material::default(),
                None,
                30.0,
                (0.01, pica::cloth::pins::PinRule::HeightBand),
                0,
                &[],
            )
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
    // 4. Virtual try-on: the demo avatar wearing a second avatar's garment (the shipped top).
    let tryon = out.join("tryon");
    let tryon_html = try_on_panel(&run, &capture, &tryon, args.quick)?;
    let html = report::write_report(&run, Some(&result), &format!("{intro}{tryon_html}"))?;
    let top = out.join("report.html");
    let redirect = "<!doctype html><meta http-equiv=\"refresh\" content=\"0; url=run/report/index.html\">\
         <a href=\"run/report/index.html\">report</a>\n";
    pica::io::write_atomic(&top, redirect.as_bytes())?;
    eprintln!("report: {} ({})", top.display(), html.display());
    Ok(())
}

/// The second avatar whose garment the demo avatar tries on (`scripts/make_tryon_avatars.sh`):
/// a top-wearer on the demo body at shape weight +2, and its tiny-body twin for `--quick`.
pub const TRYON_AVATAR: &str = "assets/avatars/top.avatar.npz";
pub const TRYON_AVATAR_QUICK: &str = "assets/avatars/top-tiny.avatar.npz";

/// Stage 4: `pica tryon` of the run with the shipped top through the capture's held-out motion
/// (kept when `dir/tryon.json` exists); returns the report's try-on section.
fn try_on_panel(run: &Path, capture: &Path, dir: &Path, quick: bool) -> anyhow::Result<String> {
    let garment = pica::io::resolve_asset(Path::new(if quick {
        TRYON_AVATAR_QUICK
    } else {
        TRYON_AVATAR
    }));
    let motion = capture.join("ground_truth/heldout/smpl_params.npz");
    let report = dir.join("tryon.json");
    if report.exists() {
        eprintln!("[4/4] try-on: reusing {}", dir.display());
    } else {
        eprintln!(
            "[4/4] try-on: the avatar wearing the garment of {} through the held-out motion \
             (implicit solver)",
            garment.display()
        );
        // As `pica tryon` would parse them: every other option keeps the command's default.
        let args = super::tryon::TryOnArgs::from_cli([
            "tryon".as_ref(),
            "--avatar".as_ref(),
            run.as_os_str(),
            "--garment".as_ref(),
            garment.as_os_str(),
            "--out".as_ref(),
            dir.as_os_str(),
            "--motion".as_ref(),
            motion.as_os_str(),
            "--cloth".as_ref(),
            "solver".as_ref(),
        ])?;
        super::tryon::run(args).context("the try-on stage")?;
    }
    // Next to the report, as the motion GIFs are.
    let report_dir = run.join("report");
    pica::io::create_dir(&report_dir)?;
    for (from, to) in [
        ("side_by_side.png", "tryon_side_by_side.png"),
        ("animation.gif", "tryon_animation.gif"),
    ] {
        std::fs::copy(dir.join(from), report_dir.join(to))
            .with_context(|| format!("copying {} into {}", from, report_dir.display()))?;
    }
    let json: serde_json::Value = serde_json::from_slice(
        &std::fs::read(&report).with_context(|| format!("{}: cannot read", report.display()))?,
    )
    .with_context(|| format!("{}: not JSON", report.display()))?;
    let num = |v: &serde_json::Value| v.as_f64().unwrap_or(f64::NAN);
    let (fit, anim, colours) = (&json["fit"], &json["animation"], &json["colours"]);
    Ok(format!(
        "<h2>Virtual try-on</h2>\n<p>The avatar wearing the garment of <code>{}</code> (another \
         avatar's clothing layer: mesh, Gaussians and colour MLP, fitted to this body), through \
         the held-out motion with the garment moved by the implicit solver. Left to right: this \
         avatar, the garment's avatar, this avatar wearing its garment (rest pose).</p>\n\
         <img src=\"tryon_side_by_side.png\"> <img src=\"tryon_animation.gif\">\n\
         <table><tr><td>garment vertices inside the body after the fit</td><td>{:.2}%</td></tr>\
         <tr><td>… in the motion, worst / mean frame</td><td>{:.2}% / {:.2}%</td></tr>\
         <tr><td>garment colour, largest channel difference from its own avatar's</td>\
         <td>{:.4}</td></tr></table>\n",
        garment.display(),
        100.0 * num(&fit["inside_after_resolve"]),
        100.0 * num(&anim["inside_max"]),
        100.0 * num(&anim["inside_mean"]),
        num(&colours["garment_difference"]),
    ))
}
