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
use crate::animate::{ClothDrive, ClothMode};
use crate::avatar::file::{AvatarFileInfo, load_avatar_file, save_avatar_file};
use crate::avatar::{Avatar, AvatarInit};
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
    /// What the avatar was built from (body model, fitted poses, clothing template).
    pub init: AvatarInit,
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
    let init = data::avatar_init_for_run(&capture, &config.data, run, data::ClothingInit::Reuse)?;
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
        init,
        state: ckpt.state,
    })
}

/// Writes `loaded` (read from `run`) as a portable avatar file ([`crate::avatar::file`]) at
/// `out`; returns what the file says about itself.
pub fn export_avatar(run: &Path, loaded: &LoadedRun, out: &Path) -> Result<AvatarFileInfo> {
    let info = AvatarFileInfo {
        source: run.display().to_string(),
        iterations: loaded.state.iteration,
        background: loaded.config.data.background,
        body_gaussians: 0,
        clothing_gaussians: 0,
        version: env!("CARGO_PKG_VERSION").to_string(),
    };
    save_avatar_file(out, &loaded.init, &loaded.avatar, &info)?;
    let written = load_avatar_file(out, &loaded.avatar.body.initial_vertices.device())?;
    Ok(written.info)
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
    /// The novel-pose clothing of each cloth driver (LBS first, as `novel_pose`), when the
    /// capture has a held-out motion and the avatar a clothing layer.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub novel_pose_cloth: Vec<DriverNovelPose>,
}

/// The held-out motion with the clothing moved by one driver ([`crate::animate`]).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct DriverNovelPose {
    pub driver: ClothMode,
    pub material: crate::cloth::Material,
    pub summary: EvalSummary,
    /// Distance of the animated clothing vertices to the ground-truth garment surface at the
    /// scored frames (`ground_truth/heldout/ground_truth/cloth.npz`), m.
    pub cloth_distance: Option<ClothDistance>,
    /// Mean fraction of the clothing vertices inside the posed body over the scored frames.
    pub inside_body: f64,
    /// Frames (motion numbering) the solver left above its tolerance.
    pub unconverged_frames: Vec<usize>,
    /// Seconds of cloth stepping over the whole motion.
    pub cloth_seconds: f64,
}

/// Point-to-surface distances of one mesh's vertices to another, pooled over frames.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ClothDistance {
    pub mean: f64,
    pub p95: f64,
    pub frames: usize,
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
    /// Cloth drivers to animate the held-out motion with, besides LBS (`pica eval --cloth`).
    pub drivers: Vec<ClothDrive>,
    /// Also write, per driver, the whole held-out motion as `motion.gif` from the first
    /// held-out camera and the Gaussians of its middle frame as `frame_NNNN.ply`, next to the
    /// driver's panels (`pica eval --motion-outputs`, `pica demo`).
    pub motion_outputs: bool,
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
    let cloth_inside_body = inside_fraction(&loaded.avatar, &frames)?;
    let (novel_pose, novel_pose_cloth) = match HeldOut::load(loaded)? {
        None => (None, Vec::new()),
        Some(held) => {
            let lbs = ClothDrive::lbs();
            let mut drives: Vec<&ClothDrive> = vec![&lbs];
            drives.extend(options.drivers.iter().filter(|d| d.mode != ClothMode::Lbs));
            let mut physics = Vec::new();
            let mut novel_pose = None;
            for drive in drives {
                let images = match drive.mode {
                    ClothMode::Lbs => out.join("novel_pose"),
                    m => out.join(format!("novel_pose_{}", m.name())),
                };
                let r = held.evaluate(
                    loaded,
                    drive,
                    &cfg,
                    lpips.as_ref(),
                    &images,
                    options.motion_outputs,
                )?;
                if drive.mode == ClothMode::Lbs {
                    novel_pose = Some(r.summary.clone());
                }
                if loaded.avatar.is_double_layer() {
                    physics.push(r);
                }
            }
            (novel_pose, physics)
        }
    };
    let result = RunEvaluation {
        iterations: loaded.state.iteration,
        train_seconds: loaded.state.elapsed_s,
        gaussians: loaded.avatar.gaussian_count(),
        novel_view,
        novel_pose,
        cloth_inside_body,
        novel_pose_cloth,
    };
    let json = serde_json::to_vec_pretty(&result)
        .map_err(|e| Error::invalid("eval.json", e.to_string()))?;
    crate::io::write_atomic(&out.join("eval.json"), &json)?;
    crate::io::write_atomic(&out.join("eval.md"), markdown(&result).as_bytes())?;
    Ok(result)
}

/// The capture's held-out motion (`CAPTURE/ground_truth/heldout/`): its views, the poses for
/// the avatar's body model and, when present, the ground-truth garment.
struct HeldOut {
    dir: PathBuf,
    capture: Capture,
    /// Every motion frame up to the last held-out one (drivers step through all of them).
    poses: Vec<crate::body::BodyParams>,
    /// The motion's frame rate (the solver steps at it), when the file records one.
    fps: Option<f64>,
    truth: Option<crate::cloth::eval::EvalSequence>,
}

impl HeldOut {
    fn load(loaded: &LoadedRun) -> Result<Option<Self>> {
        let dir = loaded.capture.root().join("ground_truth").join("heldout");
        if !dir.join("calibration.csv").exists() {
            return Ok(None);
        }
        let capture = Capture::open(&dir, &CaptureOptions::default())?;
        let body = crate::body::BodyModel::load_npz(data::body_model_path(
            &loaded.capture,
            &loaded.config.data,
        ))?;
        let seq = capture.body().ok_or_else(|| {
            Error::format(
                dir.join("smpl_params.npz"),
                "smpl_params.npz",
                "the held-out motion's body parameters",
            )
        })?;
        let fps = seq.fps();
        let seq = data::fit_sequence(seq, &body)?;
        let last = capture.frames().iter().copied().max().unwrap_or(0) as usize;
        let poses = (0..=last)
            .map(|t| seq.frame(t))
            .collect::<Result<Vec<_>>>()?;
        let truth_path = dir.join("ground_truth").join("cloth.npz");
        let truth = if truth_path.exists() {
            Some(crate::cloth::eval::EvalSequence::load_npz(&truth_path)?)
        } else {
            None
        };
        Ok(Some(Self {
            dir,
            capture,
            poses,
            fps,
            truth,
        }))
    }

    /// Animates the motion with `drive` ([`crate::animate::animate`]; LBS is what
    /// [`Avatar::render_pose`] renders) and scores every `frame_step`-th held-out frame from
    /// every held-out camera, writing the first `cfg.images` panels into `images` (and with
    /// `motion_outputs`, [`Self::write_motion`]).
    fn evaluate(
        &self,
        loaded: &LoadedRun,
        drive: &ClothDrive,
        cfg: &super::config::EvalSection,
        lpips: Option<&Lpips>,
        images: &Path,
        motion_outputs: bool,
    ) -> Result<DriverNovelPose> {
        let held = &self.capture;
        let mut drive = drive.clone();
        if let Some(fps) = self.fps {
            drive.solver.fps = fps;
        }
        let animation = crate::animate::animate(&loaded.avatar, &self.poses, &drive, |_, _| {})?;
        if motion_outputs {
            self.write_motion(loaded, &animation, images)?;
        }
        let mut views = Vec::new();
        let mut distances: Vec<f64> = Vec::new();
        let mut inside = Vec::new();
        let frames: Vec<usize> = (0..held.frames().len()).step_by(cfg.frame_step).collect();
        for (k, &f) in frames.iter().enumerate() {
            let number = held.frames()[f] as usize;
            let params = &self.poses[number];
            let animated = &animation.frames[number];
            let clothing = match drive.mode {
                ClothMode::Lbs => None,
                _ => animated.clothing.as_deref(),
            };
            for c in 0..held.cameras().len() {
                let view = held.view(f, c)?;
                let r = loaded.avatar.render_pose_with_clothing(
                    params,
                    clothing,
                    &view.camera,
                    loaded.config.data.background,
                )?;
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
            if let Some(cloth) = &animated.clothing {
                let body: Vec<DVec3> = animated.body.iter().map(|p| p.as_dvec3()).collect();
                let surface = BodySurface::new(&body, loaded.avatar.body.faces())?;
                let pts: Vec<DVec3> = cloth.iter().map(|p| p.as_dvec3()).collect();
                inside.push(crate::cloth::eval::penetration_fraction(&pts, surface, 0.0));
                if let Some(truth) = &self.truth {
                    let gt = truth.cloth.get(number).ok_or_else(|| {
                        Error::format(
                            self.dir.join("ground_truth").join("cloth.npz"),
                            "cloth_positions",
                            format!("a frame {number} (it has {})", truth.cloth.len()),
                        )
                    })?;
                    let mesh = crate::geometry::Mesh::new(
                        gt.iter().map(|p| p.as_vec3()).collect(),
                        truth.cloth_faces.clone(),
                    )?;
                    let bvh = crate::geometry::TriangleBvh::new(&mesh)?;
                    distances.extend(bvh.closest_points(cloth)?.iter().map(|c| c.distance as f64));
                }
            }
        }
        let cloth_distance = (!distances.is_empty()).then(|| {
            let mean = distances.iter().sum::<f64>() / distances.len() as f64;
            distances.sort_by(f64::total_cmp);
            let p95 = distances[((distances.len() - 1) as f64 * 0.95).round() as usize];
            ClothDistance {
                mean,
                p95,
                frames: frames.len(),
            }
        });
        Ok(DriverNovelPose {
            driver: drive.mode,
            material: drive.material,
            summary: EvalSummary::from_views(cfg.protocol, views),
            cloth_distance,
            inside_body: inside.iter().sum::<f64>() / inside.len().max(1) as f64,
            unconverged_frames: animation.unconverged.clone(),
            cloth_seconds: animation.frames.iter().map(|f| f.cloth_seconds).sum(),
        })
    }
}

impl HeldOut {
    /// `dir/motion.gif`: every frame of `animation` rendered from the first held-out camera at
    /// the motion's frame rate; `dir/frame_NNNN.ply`: the Gaussians of the middle frame (the
    /// 3DGS PLY layout that Gaussian-splatting viewers read).
    fn write_motion(
        &self,
        loaded: &LoadedRun,
        animation: &crate::animate::Animation,
        dir: &Path,
    ) -> Result<()> {
        let camera = self
            .capture
            .cameras()
            .first()
            .ok_or_else(|| Error::invalid("held-out motion", "it has no camera"))?
            .camera;
        crate::io::create_dir(dir)?;
        let clothing_of = |f: &crate::animate::AnimatedFrame| match animation.mode {
            ClothMode::Lbs => None,
            _ => f.clothing.clone(),
        };
        let mut images = Vec::with_capacity(animation.frames.len());
        for (t, frame) in animation.frames.iter().enumerate() {
            let r = loaded.avatar.render_pose_with_clothing(
                &self.poses[t],
                clothing_of(frame).as_deref(),
                &camera,
                loaded.config.data.background,
            )?;
            images.push(crate::animate::output::rgb8(&eval::tensor_image(r.rgb)?)?);
        }
        crate::animate::output::write_gif(
            &dir.join("motion.gif"),
            &images,
            self.fps.unwrap_or(30.0),
        )?;
        let middle = animation.frames.len() / 2;
        let g = loaded.avatar.pose_gaussians(
            &self.poses[middle],
            clothing_of(&animation.frames[middle]).as_deref(),
            &camera,
        )?;
        let rgb = g.features.clone().narrow(1, 0, 3);
        let cloud = crate::export::GaussianCloud::from_baked_tensors(
            g.means,
            g.scales,
            g.quats,
            g.opacities,
            rgb,
        )?;
        crate::export::write_gaussian_ply(dir.join(format!("frame_{middle:04}.ply")), &cloud)
    }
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
        sum += crate::cloth::eval::inside_fraction(&cloth.positions, &m.body)?;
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
    if !r.novel_pose_cloth.is_empty() {
        s.push_str(
            "\nNovel poses by cloth driver (`pica eval --cloth`; distances: animated clothing \
             vertices to the ground-truth garment surface):\n\n\
             | clothing | PSNR ↑ | SSIM ↑ | LPIPS ↓ | label IoU ↑ | to truth, mean (mm) ↓ | p95 (mm) ↓ | inside body ↓ | unconverged frames | cloth s |\n\
             |---|---|---|---|---|---|---|---|---|---|\n",
        );
        for d in &r.novel_pose_cloth {
            let e = &d.summary;
            s.push_str(&format!(
                "| {} | {:.2} | {:.4} | {} | {} | {} | {} | {:.2}% | {} | {:.1} |\n",
                d.driver.name(),
                e.mean.psnr,
                e.mean.ssim,
                fmt_opt(e.mean.lpips, 4),
                fmt_opt(e.mean.label_iou, 3),
                fmt_opt(d.cloth_distance.as_ref().map(|c| 1e3 * c.mean), 1),
                fmt_opt(d.cloth_distance.as_ref().map(|c| 1e3 * c.p95), 1),
                100.0 * d.inside_body,
                d.unconverged_frames.len(),
                d.cloth_seconds
            ));
        }
    }
    s
}
