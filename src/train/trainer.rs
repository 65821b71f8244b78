//! The stage-1 training loop (PICA §3.3): random (frame, camera) samples, the full loss
//! `L = L_color + L_mask + L_seg + L_opac + L_geo`, one Adam with per-group learning rates,
//! periodic evaluation, PNG snapshots, atomic checkpoints and exact resume.
//!
//! A run folder holds `config.resolved.toml`, `run.json` (the capture it trains on),
//! `metrics.jsonl` (losses per logged iteration), `eval.jsonl` (periodic held-out scores),
//! `snapshots/` and `checkpoints/`.

use super::checkpoint::{self, Checkpoint, TrainState};
use super::config::TrainConfig;
use super::data;
use super::eval::{self, EvalSummary};
use super::log::MetricsLog;
use super::losses;
use super::sampler::ViewSampler;
use super::spike;
use crate::avatar::{Avatar, AvatarInit};
use crate::capture::Capture;
use crate::metrics::Lpips;
use crate::{Error, Result};
use burn::module::Module;
use burn::optim::{AdamConfig, ModuleOptimizer};
use burn::tensor::{Device, Tensor};
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value, json};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// `run.json`: what a run trains on.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RunInfo {
    /// The capture folder (absolute).
    pub capture: PathBuf,
    pub version: String,
}

/// The loss terms of one iteration (unweighted values) and their weighted total.
#[derive(Debug, Clone, Default)]
pub struct StepStats {
    pub iteration: usize,
    pub total: f64,
    pub terms: Vec<(&'static str, f64)>,
    pub psnr: f64,
    pub seconds: f64,
    /// The sample: training frame and camera index.
    pub frame: usize,
    pub camera: usize,
    /// The global gradient norm before the spike guard, and the factor the guard scaled the
    /// gradient by (1 = not clipped; [`super::spike`]).
    pub grad_norm: f64,
    pub grad_scale: f64,
}

impl StepStats {
    fn record(&self, elapsed_s: f64) -> Map<String, Value> {
        let mut m = Map::new();
        m.insert("iteration".into(), json!(self.iteration));
        m.insert("elapsed_s".into(), json!(elapsed_s));
        m.insert("loss".into(), json!(self.total));
        m.insert("psnr".into(), json!(self.psnr));
        m.insert("step_s".into(), json!(self.seconds));
        m.insert("frame".into(), json!(self.frame));
        m.insert("camera".into(), json!(self.camera));
        m.insert("grad_norm".into(), json!(self.grad_norm));
        m.insert("grad_scale".into(), json!(self.grad_scale));
        for (k, v) in &self.terms {
            m.insert((*k).into(), json!(v));
        }
        m
    }
}

/// A training run in progress.
pub struct Trainer {
    pub config: TrainConfig,
    pub capture: Capture,
    pub avatar: Avatar,
    pub state: TrainState,
    pub run: PathBuf,
    init: AvatarInit,
    optim: ModuleOptimizer,
    sampler: ViewSampler,
    lpips: Option<Lpips>,
    device: Device,
}

/// The LPIPS weights a config asks for (`loss.lpips_weights`, else the shipped AlexNet file).
pub fn lpips_weights_path(config: &TrainConfig) -> PathBuf {
    config
        .loss
        .lpips_weights
        .clone()
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("assets/lpips/alex.npz"))
}

fn adam() -> ModuleOptimizer {
    // 3DGS's Adam: β = (0.9, 0.999), ε = 1e-15.
    AdamConfig::new().with_epsilon(1e-15).init()
}

/// Decodes every image of the training views once before training starts, so a corrupt file
/// stops the run at its start (naming the file), not hours in; a bar on a terminal.
fn decode_training_views(capture: &Capture) -> Result<()> {
    let views = capture.views_of(&capture.split().train);
    let bar = if std::io::IsTerminal::is_terminal(&std::io::stderr()) {
        super::progress::bar(views.len() as u64, "decode ")
    } else {
        indicatif::ProgressBar::hidden()
    };
    bar.set_message("checking the training images");
    capture.decode_views(&views, || bar.inc(1))?;
    bar.finish_and_clear();
    Ok(())
}

impl Trainer {
    /// Starts a fresh run in `run` (which must not hold checkpoints) or, with `resume`, continues
    /// the newest checkpoint there. The resolved config and `run.json` are written on start.
    pub fn new(config: TrainConfig, capture_dir: &Path, run: &Path, resume: bool) -> Result<Self> {
        let device = crate::backend::device(config.runtime.backend)?.autodiff();
        let capture = data::open_capture(capture_dir, &config.data)?;
        decode_training_views(&capture)?;
        let existing = checkpoint::latest(run)?;
        if let (Some(dir), false) = (&existing, resume) {
            return Err(Error::invalid(
                "run folder",
                format!(
                    "{} already holds checkpoint {}; pass --resume to continue it or choose a new --out",
                    run.display(),
                    dir.display()
                ),
            ));
        }
        let clothing_init = if existing.is_some() {
            data::ClothingInit::Reuse
        } else {
            data::ClothingInit::Compute
        };
        let init = data::avatar_init_for_run(&capture, &config.data, run, clothing_init)?;
        let mut restored = None;
        let mut optim = adam();
        let mut state = TrainState {
            iteration: 0,
            elapsed_s: 0.0,
            version: env!("CARGO_PKG_VERSION").into(),
            spike: Default::default(),
        };
        if let (Some(dir), true) = (existing, resume) {
            let ckpt = checkpoint::load(&dir)?;
            restored = Some(Avatar::from_record_bytes(
                &init,
                &config.avatar,
                &device,
                ckpt.avatar.clone(),
                &dir.join("avatar.bpk"),
            )?);
            optim = optim
                .from_bytes(burn::tensor::Bytes::from_bytes_vec(ckpt.optimizer.clone()))
                .map_err(|e| {
                    Error::format(dir.join("optimizer.bpk"), "optimizer", e.to_string())
                })?;
            state = ckpt.state;
            tracing::info!(
                "resuming {} at iteration {}",
                dir.display(),
                state.iteration
            );
        }
        let avatar = match restored {
            Some(a) => a,
            None => Avatar::new(&init, &config.avatar, &device)?,
        };
        crate::io::create_dir(run)?;
        crate::config::save_resolved(&config, run)?;
        let info = RunInfo {
            capture: std::fs::canonicalize(capture_dir).map_err(|e| Error::io(capture_dir, e))?,
            version: env!("CARGO_PKG_VERSION").into(),
        };
        let info_bytes = serde_json::to_vec_pretty(&info)
            .map_err(|e| Error::invalid("run.json", e.to_string()))?;
        crate::io::write_atomic(&run.join("run.json"), &info_bytes)?;
        let sampler = ViewSampler::new(
            config.runtime.seed,
            capture.frames().len(),
            capture.split().train.clone(),
        )?;
        let lpips = if config.loss.lpips > 0.0 || config.eval.lpips {
            Some(Lpips::load(&lpips_weights_path(&config), &device)?)
        } else {
            None
        };
        Ok(Self {
            config,
            capture,
            avatar,
            state,
            run: run.to_path_buf(),
            init,
            optim,
            sampler,
            lpips,
            device,
        })
    }

    /// The avatar's initialisation (body model, poses, clothing template).
    pub fn init(&self) -> &AvatarInit {
        &self.init
    }

    /// The LPIPS network, when the config uses it.
    pub fn lpips(&self) -> Option<&Lpips> {
        self.lpips.as_ref()
    }

    /// One optimisation step on the next sample.
    pub fn step(&mut self) -> Result<StepStats> {
        let start = Instant::now();
        let view = self.next_view()?;
        self.step_on(view, start)
    }

    /// The view of the next sample, decoded (nothing changes yet).
    fn next_view(&self) -> Result<crate::capture::View> {
        let s = self.sampler.sample(self.state.iteration);
        self.capture.view(s.frame, s.camera)
    }

    /// The optimisation step of the next sample on its `view` (timed from `start`).
    fn step_on(&mut self, view: crate::capture::View, start: Instant) -> Result<StepStats> {
        let it = self.state.iteration;
        let iterations = self.config.train.iterations;
        let s = self.sampler.sample(it);
        let w = self.config.loss.clone();
        let progress = it as f32 / iterations.max(1) as f32;
        let t_load = start.elapsed().as_secs_f64();
        let wants_regularizers = w.laplacian + w.normal + w.collision + w.distance + w.strain > 0.0;
        let (r, reg, rt) = if wants_regularizers {
            let (r, reg, rt) = self.avatar.render_with_regularizers(
                s.frame,
                &view.camera,
                self.config.data.background,
                progress,
            )?;
            (r, Some(reg), rt)
        } else {
            let (r, rt) = self.avatar.render_timed(
                s.frame,
                &view.camera,
                self.config.data.background,
                progress,
            )?;
            (r, None, rt)
        };
        let t_render = start.elapsed().as_secs_f64();
        let target = view.image_tensor(&self.device);
        let mut terms: Vec<(&'static str, f64, Tensor<1>)> = Vec::new();
        let mse = losses::mse(r.rgb.clone(), target.clone());
        let mse_value = mse.clone().into_scalar::<f32>() as f64;
        terms.push(("mse", w.mse, mse));
        if w.ssim > 0.0 {
            let ssim = crate::metrics::ssim(r.rgb.clone(), target.clone())?;
            terms.push(("ssim", w.ssim, ssim.neg().add_scalar(1.0)));
        }
        if w.lpips > 0.0
            && it >= w.lpips_start
            && let Some(lpips) = &self.lpips
        {
            terms.push(("lpips", w.lpips, lpips.forward(r.rgb.clone(), target)?));
        }
        if w.mask > 0.0 {
            let mask = view.mask_tensor(&self.device);
            terms.push(("mask", w.mask, losses::mask_l2(r.alpha.clone(), mask)));
        }
        if w.seg > 0.0
            && self.avatar.is_double_layer()
            && let Some(cloth) = view.cloth_mask_tensor(&self.device)
        {
            terms.push(("seg", w.seg, losses::seg_bce(r.label.clone(), cloth)));
        }
        if w.opacity > 0.0 {
            terms.push((
                "opacity",
                w.opacity,
                losses::opacity_sparsity(r.opacities.clone()),
            ));
        }
        if let Some(reg) = reg {
            for (name, weight, t) in [
                ("laplacian", w.laplacian, reg.laplacian),
                ("normal", w.normal, reg.normal),
                ("collision", w.collision, reg.collision),
                ("distance", w.distance, reg.distance),
                ("strain", w.strain, reg.strain),
            ] {
                if weight > 0.0 {
                    terms.push((name, weight, t));
                }
            }
        }
        let mut total = terms[0].2.clone().mul_scalar(terms[0].1);
        for (_, weight, t) in &terms[1..] {
            total = total + t.clone().mul_scalar(*weight);
        }
        let total_value = total.clone().into_scalar::<f32>() as f64;
        if !total_value.is_finite() {
            return Err(Error::invalid(
                "training loss",
                format!(
                    "a finite value at iteration {it} (frame {}, camera {}), got {total_value}; \
                     lower the learning rates",
                    s.frame,
                    self.capture.cameras()[s.camera].name
                ),
            ));
        }
        let term_values: Vec<(&'static str, f64)> = terms
            .iter()
            .map(|(k, _, t)| (*k, t.clone().into_scalar::<f32>() as f64))
            .collect();
        let t_loss = start.elapsed().as_secs_f64();
        let mut grads = total.backward();
        let t_backward = start.elapsed().as_secs_f64();
        let factor = self.config.lr.schedule.factor(it, iterations);
        let mut avatar = self.avatar.clone();
        let groups = self.avatar.grouped_grads(&mut grads);
        let grad_norm = groups
            .iter()
            .map(|(_, g)| spike::grad_norm_squared(&self.avatar, g))
            .sum::<f64>()
            .sqrt();
        let grad_scale = self
            .state
            .spike
            .observe(grad_norm, self.config.train.clip_spikes);
        for (group, mut group_grads) in groups {
            let lr = self.config.lr.base(group) * factor;
            if lr > 0.0 && !group_grads.is_empty() {
                if grad_scale < 1.0 {
                    group_grads = spike::scale_grads(&self.avatar, group_grads, grad_scale);
                }
                avatar = self.optim.step(lr, avatar, group_grads);
            }
        }
        self.avatar = avatar;
        self.state.iteration += 1;
        let seconds = start.elapsed().as_secs_f64();
        tracing::debug!(
            "it {it}: load {t_load:.3}s, render {:.3}s (deform {:.3}, gaussians {:.3}, colour {:.3}, splat {:.3}), \
             losses {:.3}s, backward {:.3}s, optimiser {:.3}s",
            t_render - t_load,
            rt.deform,
            rt.gaussians,
            rt.color,
            rt.splat,
            t_loss - t_render,
            t_backward - t_loss,
            seconds - t_backward
        );
        self.state.elapsed_s += seconds;
        Ok(StepStats {
            iteration: it,
            total: total_value,
            terms: term_values,
            psnr: losses::psnr_from_mse(mse_value),
            seconds,
            frame: s.frame,
            camera: s.camera,
            grad_norm,
            grad_scale,
        })
    }

    /// Writes a checkpoint of the current state.
    pub fn checkpoint(&self) -> Result<PathBuf> {
        let avatar = self.avatar.record_bytes()?;
        let optimizer = self
            .optim
            .into_bytes()
            .map_err(|e| Error::invalid("optimizer record", e.to_string()))?;
        checkpoint::save(
            &self.run,
            &Checkpoint {
                state: self.state.clone(),
                avatar,
                optimizer: optimizer.to_vec(),
            },
            self.config.train.keep_checkpoints,
        )
    }

    /// Held-out views for periodic evaluation: `n` test cameras spread over the list (training
    /// cameras when nothing is held out), each on a training frame spread over the sequence.
    pub fn periodic_views(&self, n: usize) -> Vec<(usize, usize)> {
        let split = self.capture.split();
        let cams = if split.test.is_empty() {
            &split.train
        } else {
            &split.test
        };
        spread_views(self.capture.frames().len(), cams, n)
    }

    /// Scores the avatar on `views` (frame, camera) without gradients.
    pub fn evaluate(&self, views: &[(usize, usize)], images: Option<&Path>) -> Result<EvalSummary> {
        let avatar = self.avatar.valid();
        let lpips = if self.config.eval.lpips {
            self.lpips.as_ref()
        } else {
            None
        };
        eval::evaluate_views(
            &avatar,
            &self.capture,
            views,
            &self.config.eval,
            self.config.data.background,
            lpips,
            images,
        )
    }

    /// Runs until `config.train.iterations` with logging, evaluation, snapshots and checkpoints;
    /// `show_progress` draws an indicatif bar.
    pub fn run(&mut self, show_progress: bool) -> Result<()> {
        let total = self.config.train.iterations;
        let t = &self.config.train;
        let max_minutes = t.max_minutes;
        let (log_every, eval_every, snap_every, ckpt_every) = (
            t.log_every,
            t.eval_every,
            t.snapshot_every,
            t.checkpoint_every,
        );
        let mut log = MetricsLog::open(&self.run.join("metrics.jsonl"), self.state.iteration)?;
        let mut eval_log = MetricsLog::open(&self.run.join("eval.jsonl"), self.state.iteration)?;
        let bar = if show_progress {
            super::progress::bar(total as u64, "train  ")
        } else {
            indicatif::ProgressBar::hidden()
        };
        bar.set_position(self.state.iteration as u64);
        let periodic = self.periodic_views(self.config.eval.periodic_views);
        let mut ema_psnr: Option<f64> = None;
        while self.state.iteration < total {
            if max_minutes > 0.0 && self.state.elapsed_s >= 60.0 * max_minutes {
                break; // a resumed run whose budget was already spent
            }
            let start = Instant::now();
            let view = match self.next_view() {
                Ok(v) => v,
                Err(e) => {
                    // A file that went bad after the pre-decode: keep the work done so far.
                    bar.abandon();
                    let kept = self.checkpoint()?;
                    return Err(Error::invalid(
                        "training data",
                        format!(
                            "{e}; the run was checkpointed at iteration {} in {} (fix the file, then --resume)",
                            self.state.iteration,
                            kept.display()
                        ),
                    ));
                }
            };
            let stats = self.step_on(view, start)?;
            let done = self.state.iteration;
            ema_psnr = Some(match ema_psnr {
                Some(e) => 0.9 * e + 0.1 * stats.psnr,
                None => stats.psnr,
            });
            bar.set_position(done as u64);
            bar.set_message(format!(
                "loss {:.4}  psnr {:.2} dB  {:.2} s/it",
                stats.total,
                ema_psnr.unwrap_or(0.0),
                stats.seconds
            ));
            if stats.iteration.is_multiple_of(log_every) || done == total {
                log.write(&stats.record(self.state.elapsed_s))?;
            }
            if snap_every > 0
                && (done.is_multiple_of(snap_every) || done == total)
                && let Some(&(f, c)) = periodic.first()
            {
                self.snapshot(f, c, done)?;
            }
            if (eval_every > 0 && done.is_multiple_of(eval_every)) || done == total {
                let summary = self.evaluate(&periodic, None)?;
                let mut rec = summary.record();
                rec.insert("iteration".into(), json!(stats.iteration));
                eval_log.write(&rec)?;
                bar.println(format!(
                    "iteration {done}: held-out PSNR {:.2} dB, SSIM {:.4}",
                    summary.mean.psnr, summary.mean.ssim
                ));
            }
            let out_of_time = max_minutes > 0.0 && self.state.elapsed_s >= 60.0 * max_minutes;
            if (ckpt_every > 0 && done.is_multiple_of(ckpt_every)) || done == total || out_of_time {
                self.checkpoint()?;
            }
            if out_of_time && done < total {
                bar.println(format!(
                    "stopping at iteration {done}: the {max_minutes} min budget (train.max_minutes) is spent"
                ));
                if eval_every == 0 || !done.is_multiple_of(eval_every) {
                    let summary = self.evaluate(&periodic, None)?;
                    let mut rec = summary.record();
                    rec.insert("iteration".into(), json!(stats.iteration));
                    eval_log.write(&rec)?;
                }
                break;
            }
        }
        bar.finish_with_message(format!(
            "done: {} of {total} iterations in {:.0} s",
            self.state.iteration, self.state.elapsed_s
        ));
        Ok(())
    }

    /// `snapshots/it-NNNNNNN.png`: ground truth | render of view (frame, camera).
    fn snapshot(&self, frame: usize, camera: usize, iteration: usize) -> Result<()> {
        let avatar = self.avatar.valid();
        let view = self.capture.view(frame, camera)?;
        let r = avatar.render(frame, &view.camera, self.config.data.background, 1.0)?;
        let pred = eval::tensor_image(r.rgb)?;
        let path = self
            .run
            .join("snapshots")
            .join(format!("it-{iteration:07}.png"));
        eval::write_side_by_side(&path, &[&view.image, &pred])
    }
}

/// `n` (frame, camera) pairs: cameras evenly spread over `cams`, frames evenly spread over
/// `0..frames`.
pub fn spread_views(frames: usize, cams: &[usize], n: usize) -> Vec<(usize, usize)> {
    let k = n.min(cams.len());
    (0..k)
        .map(|i| {
            let f = if k > 1 {
                i * frames.saturating_sub(1) / (k - 1)
            } else {
                0
            };
            (f, cams[i * cams.len() / k])
        })
        .collect()
}
