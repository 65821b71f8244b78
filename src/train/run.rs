//! A finished (or interrupted) run loaded back for evaluation: `pica eval RUN`.
//!
//! Writes `RUN/eval/eval.json`, `RUN/eval/eval.md` and side-by-side images: novel views (test
//! cameras on training frames), novel poses (the capture's `ground_truth/heldout/` motion, when
//! present), the clothing-label IoU and the clothing-inside-body fraction of the posed meshes.

use super::checkpoint;
use super::config::{Protocol, TrainConfig};
use super::data;
use super::eval::{self, EvalSummary};
use super::trainer::{RunInfo, lpips_weights_path};
use crate::avatar::Avatar;
use crate::capture::{Capture, CaptureOptions};
use crate::cloth::energy::contact::BodySurface;
use crate::metrics::Lpips;
use crate::{Error, Result};
use burn::module::Module;
use glam::DVec3;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// A run's avatar with what it was trained on.
pub struct LoadedRun {
    pub config: TrainConfig,
    pub capture: Capture,
    /// The avatar in evaluation mode (no autodiff).
    pub avatar: Avatar,
    pub state: checkpoint::TrainState,
}

/// Loads `run`'s config, capture (`capture` overrides `run.json`) and newest checkpoint.
pub fn load_run(run: &Path, capture: Option<&Path>) -> Result<LoadedRun> {
    let config_path = run.join("config.resolved.toml");
    let config: TrainConfig = crate::config::load_config(&config_path, &[])?;
    let capture_dir: PathBuf = match capture {
        Some(c) => c.to_path_buf(),
        None => {
            let p = run.join("run.json");
            let bytes = std::fs::read(&p).map_err(|e| Error::io(&p, e))?;
            let info: RunInfo = serde_json::from_slice(&bytes).map_err(|e| {
                Error::format(&p, "capture", format!("run.json with a capture path ({e})"))
            })?;
            info.capture
        }
    };
    let capture = data::open_capture(&capture_dir, &config.data)?;
    let init = data::avatar_init(&capture, &config.data)?;
    let device = crate::backend::device(config.runtime.backend)?;
    let dir = checkpoint::latest(run)?.ok_or_else(|| {
        Error::invalid(
            "run folder",
            format!("{} holds no checkpoint (train it first)", run.display()),
        )
    })?;
    let ckpt = checkpoint::load(&dir)?;
    let avatar = Avatar::from_record_bytes(
        &init,
        &config.avatar,
        &device,
        ckpt.avatar,
        &dir.join("avatar.bpk"),
    )?
    .valid();
    Ok(LoadedRun {
        config,
        capture,
        avatar,
        state: ckpt.state,
    })
}

/// Everything `pica eval` reports.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RunEvaluation {
    pub iterations: usize,
    pub train_seconds: f64,
    pub gaussians: usize,
    pub novel_view: EvalSummary,
    pub novel_pose: Option<EvalSummary>,
    /// Mean over evaluated frames of the fraction of clothing vertices inside the body
    /// (signed distance to the posed body surface < 0).
    pub cloth_inside_body: Option<f64>,
}

/// Options of [`evaluate_run`].
#[derive(Debug, Clone, Default)]
pub struct EvalOptions {
    pub protocol: Option<Protocol>,
    /// Evaluate every n-th training frame (default: the config's `eval.frame_step`).
    pub frame_step: Option<usize>,
    /// Side-by-side PNGs per set (default: the config's `eval.images`).
    pub images: Option<usize>,
    /// See [`super::config::EvalSection::held_out_of`] (default: the config's).
    pub held_out_of: Option<usize>,
    /// Output folder (default `RUN/eval`).
    pub out: Option<PathBuf>,
    pub lpips: Option<bool>,
}

/// Evaluates a loaded run and writes `eval.json`, `eval.md` and images into the output folder.
pub fn evaluate_run(
    run: &Path,
    loaded: &LoadedRun,
    options: &EvalOptions,
) -> Result<RunEvaluation> {
    let mut cfg = loaded.config.eval.clone();
    if let Some(p) = options.protocol {
        cfg.protocol = p;
    }
    if let Some(s) = options.frame_step {
        cfg.frame_step = s.max(1);
    }
    if let Some(l) = options.lpips {
        cfg.lpips = l;
    }
    if let Some(n) = options.images {
        cfg.images = n;
    }
    if let Some(n) = options.held_out_of {
        cfg.held_out_of = n;
    }
    let out = options.out.clone().unwrap_or_else(|| run.join("eval"));
    crate::io::create_dir(&out)?;
    let device = crate::backend::device(loaded.config.runtime.backend)?;
    let lpips = if cfg.lpips {
        Some(Lpips::load(&lpips_weights_path(&loaded.config), &device)?)
    } else {
        None
    };
    let capture = &loaded.capture;
    let cams = novel_view_cameras(capture, cfg.held_out_of)?;
    let frames: Vec<usize> = (0..capture.frames().len())
        .step_by(cfg.frame_step)
        .collect();
    let views: Vec<(usize, usize)> = frames
        .iter()
        .flat_map(|&f| cams.iter().map(move |&c| (f, c)))
        .collect();
    let bar = crate::train::progress::bar(views.len() as u64, "eval   ");
    let mut summary_views = Vec::new();
    for chunk in views.chunks(8) {
        let s = eval::evaluate_views(
            &loaded.avatar,
            capture,
            chunk,
            &cfg,
            loaded.config.data.background,
            lpips.as_ref(),
            (summary_views.len() < cfg.images).then_some(out.join("novel_view").as_path()),
        )?;
        summary_views.extend(s.views);
        bar.inc(chunk.len() as u64);
    }
    bar.finish_and_clear();
    let novel_view = EvalSummary::from_views(cfg.protocol, summary_views);
    let novel_pose = evaluate_heldout(loaded, &cfg, lpips.as_ref(), &out)?;
    let cloth_inside_body = inside_fraction(&loaded.avatar, &frames)?;
    let result = RunEvaluation {
        iterations: loaded.state.iteration,
        train_seconds: loaded.state.elapsed_s,
        gaussians: loaded.avatar.gaussian_count(),
        novel_view,
        novel_pose,
        cloth_inside_body,
    };
    let json = serde_json::to_vec_pretty(&result)
        .map_err(|e| Error::invalid("eval.json", e.to_string()))?;
    crate::io::write_atomic(&out.join("eval.json"), &json)?;
    crate::io::write_atomic(&out.join("eval.md"), markdown(&result).as_bytes())?;
    Ok(result)
}

/// Novel poses: the held-out motion in `CAPTURE/ground_truth/heldout/`, rendered with
/// [`Avatar::render_pose`] from its cameras.
fn evaluate_heldout(
    loaded: &LoadedRun,
    cfg: &super::config::EvalSection,
    lpips: Option<&Lpips>,
    out: &Path,
) -> Result<Option<EvalSummary>> {
    let dir = loaded.capture.root().join("ground_truth").join("heldout");
    if !dir.join("calibration.csv").exists() {
        return Ok(None);
    }
    let held = Capture::open(&dir, &CaptureOptions::default())?;
    let body = crate::body::BodyModel::load_npz(data::body_model_path(
        &loaded.capture,
        &loaded.config.data,
    ))?;
    let seq = held.body().ok_or_else(|| {
        Error::format(
            dir.join("smpl_params.npz"),
            "smpl_params.npz",
            "the held-out motion's body parameters",
        )
    })?;
    let seq = data::fit_sequence(seq, &body)?;
    let images = out.join("novel_pose");
    let mut views = Vec::new();
    let frames: Vec<usize> = (0..held.frames().len()).step_by(cfg.frame_step).collect();
    for (k, &f) in frames.iter().enumerate() {
        let params = seq.frame(held.frames()[f] as usize)?;
        for c in 0..held.cameras().len() {
            let view = held.view(f, c)?;
            let r =
                loaded
                    .avatar
                    .render_pose(&params, &view.camera, loaded.config.data.background)?;
            let cloth_mask = eval::scored_cloth_mask(&loaded.avatar, &view);
            let (mut s, pred, label) =
                eval::score_view(r, &view.image, &view.mask, cloth_mask, cfg.protocol, lpips)?;
            s.frame = view.frame;
            s.camera = view.camera_name.clone();
            if k * held.cameras().len() + c < cfg.images {
                eval::write_view_panels(
                    &images.join(format!("{}_{:06}.png", view.camera_name, view.frame)),
                    &view.image,
                    &pred,
                    &label,
                    cloth_mask,
                )?;
            }
            views.push(s);
        }
    }
    Ok(Some(EvalSummary::from_views(cfg.protocol, views)))
}

/// The camera positions scored for novel views: the run's test cameras (its training cameras when
/// nothing is held out), cut to those an `held_out_of`-camera even split also holds out.
pub fn novel_view_cameras(capture: &Capture, held_out_of: usize) -> Result<Vec<usize>> {
    let split = capture.split();
    let cams = if split.test.is_empty() {
        split.train.clone()
    } else {
        split.test.clone()
    };
    if held_out_of == 0 {
        return Ok(cams);
    }
    let n = capture.cameras().len();
    if held_out_of >= n {
        return Err(Error::invalid(
            "eval.held_out_of",
            format!("0 or fewer than the capture's {n} cameras, got {held_out_of}"),
        ));
    }
    let trained =
        crate::capture::split::farthest_point_views(&capture.camera_centers(), held_out_of);
    let kept: Vec<usize> = cams.into_iter().filter(|c| !trained.contains(c)).collect();
    if kept.is_empty() {
        return Err(Error::invalid(
            "eval.held_out_of",
            format!(
                "a split that leaves some of the run's test cameras; {held_out_of} leaves none"
            ),
        ));
    }
    Ok(kept)
}

/// Mean fraction of clothing vertices inside the posed body over `frames`.
fn inside_fraction(avatar: &Avatar, frames: &[usize]) -> Result<Option<f64>> {
    let mut sum = 0.0;
    let mut n = 0usize;
    for &t in frames {
        let m = avatar.posed_meshes(t)?;
        let Some(cloth) = &m.clothing else {
            return Ok(None);
        };
        let body_pos: Vec<DVec3> = m.body.positions.iter().map(|p| p.as_dvec3()).collect();
        let surface = BodySurface::new(&body_pos, &m.body.faces)?;
        let pts: Vec<DVec3> = cloth.positions.iter().map(|p| p.as_dvec3()).collect();
        sum += crate::cloth::eval::penetration_fraction(&pts, surface, 0.0);
        n += 1;
    }
    Ok((n > 0).then(|| sum / n as f64))
}

fn fmt_opt(v: Option<f64>, digits: usize) -> String {
    v.map(|v| format!("{v:.digits$}"))
        .unwrap_or_else(|| "–".into())
}

/// The Markdown table of `pica eval`.
pub fn markdown(r: &RunEvaluation) -> String {
    let mut s = String::new();
    s.push_str(&format!(
        "# Evaluation\n\n{} iterations, {:.0} s of training, {} Gaussians.\n\n",
        r.iterations, r.train_seconds, r.gaussians
    ));
    s.push_str("| set | protocol | views | PSNR ↑ | SSIM ↑ | LPIPS ↓ | label IoU ↑ |\n|---|---|---|---|---|---|---|\n");
    let mut row = |name: &str, e: &EvalSummary| {
        s.push_str(&format!(
            "| {name} | {:?} | {} | {:.2} | {:.4} | {} | {} |\n",
            e.protocol,
            e.views.len(),
            e.mean.psnr,
            e.mean.ssim,
            fmt_opt(e.mean.lpips, 4),
            fmt_opt(e.mean.label_iou, 3)
        ));
    };
    row("novel view", &r.novel_view);
    if let Some(p) = &r.novel_pose {
        row("novel pose", p);
    }
    if let Some(f) = r.cloth_inside_body {
        s.push_str(&format!(
            "\nClothing vertices inside the body: {:.2}% (mean over evaluated frames).\n",
            100.0 * f
        ));
    }
    s
}
