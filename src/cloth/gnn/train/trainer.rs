//! [`GnnTrainer`]: HOOD's training loop (research note §5.2–5.4) on pica's energies.
//!
//! Per iteration: draw a [`Sample`], then for each of the curriculum's rollout steps run the
//! network (adding to the normalisers while they accumulate), score the prediction with the
//! incremental potential ([`prediction_potential`]), back-propagate, clip the global gradient
//! norm and take one Adam step; the next step starts from the detached prediction (no
//! back-propagation through time). The first `warmup_iterations` only accumulate the
//! normalisers. Learning rate and collision weight follow HOOD's schedules in optimiser steps.
//!
//! Run folder: `config.resolved.toml`, `metrics.jsonl`, `checkpoints/it-NNNNNNN/{gnn.bpk,
//! optimizer.bpk, state.json}` (atomic, see [`crate::train::checkpoint`]), and at the end
//! `model.bpk` (the trained model, normalisers inside) and `summary.json`. A resumed run
//! reproduces an uninterrupted one exactly: samples are drawn from `(seed, iteration)` and the
//! checkpoint holds the weights, the normalisers and Adam's moments.

use super::config::GnnTrainConfig;
use super::data::{Sample, TrainingSet};
use super::loss::{LossBody, prediction_potential};
use super::solver_states::{add_solver_tracks, solver_case_indices};
use super::teacher::{TeacherBody, solver_target, teacher_model};
use crate::cloth::energy::{
    BendingRest, CollisionParams, EnergyValues, FrictionParams, MaterialTensors, PotentialParams,
    TERM_NAMES, scalar,
};
use crate::cloth::gnn::presolve::collision_presolve;
use crate::cloth::gnn::{ClothGnn, NodeType, StepState, tensor_rows};
use crate::train::checkpoint::{self, Checkpoint, TrainState};
use crate::train::log::MetricsLog;
use crate::{Error, Result};
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::tensor::{DType, Device, Tensor, TensorData};
use glam::Vec3;
use serde::Serialize;
use serde_json::{Map, Value, json};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The solver tracks' cache in the run folder ([`super::solver_states`]).
pub const SOLVER_STATES: &str = "solver_states.npz";

fn already_holds(run: &Path, dir: &Path) -> Error {
    Error::invalid(
        "run folder",
        format!(
            "{} already holds checkpoint {}; pass --resume to continue it or choose a new --out",
            run.display(),
            dir.display()
        ),
    )
}

/// `gnn`, read from `path`, was built for the run's `[model]` (`holder` words the error).
fn same_model(
    gnn: &ClothGnn,
    model: &crate::cloth::gnn::GnnConfig,
    path: &Path,
    holder: &str,
) -> Result<()> {
    if gnn.config() == model {
        return Ok(());
    }
    Err(Error::format(
        path,
        "config",
        format!("the run's [model] ({model:?}){holder} {:?}", gnn.config()),
    ))
}

/// Name of the model record inside a checkpoint folder.
pub const CHECKPOINT_MODEL: &str = "gnn.bpk";

/// What one iteration did.
#[derive(Debug, Clone, Serialize)]
pub struct IterationStats {
    pub iteration: usize,
    pub rollout_steps: usize,
    pub warm_start: bool,
    /// Whether the sample started from a solver state (`[data] solver_cases`).
    pub solver_start: bool,
    /// Whether an optimiser step was taken (false during the normaliser warm-up).
    pub optimised: bool,
    /// Mean over the rollout steps of each term of the potential at the prediction, J.
    pub terms: EnergyValues,
    /// Mean over the rollout steps of the loss: `energy_weight · E + solver_target_weight ·
    /// L_target`.
    pub total: f64,
    /// Mean over the rollout steps of `L_target` ([`super::teacher`]; 0 when it is off).
    pub target: f64,
    /// Mean over the steps of the free vertices' mean distance from the prediction to the
    /// solver's minimiser, m (0 when the term is off).
    pub target_distance: f64,
    /// Global gradient norm before clipping, mean over the steps.
    pub grad_norm: f64,
    pub learning_rate: f64,
    pub collision_weight: f64,
    pub seconds: f64,
}

impl IterationStats {
    fn record(&self, elapsed_s: f64) -> Map<String, Value> {
        let mut m = Map::new();
        m.insert("iteration".into(), json!(self.iteration));
        m.insert("loss".into(), json!(self.total));
        for (name, v) in TERM_NAMES.iter().zip(self.terms.to_array()) {
            m.insert((*name).into(), json!(v));
        }
        m.insert("target".into(), json!(self.target));
        m.insert("target_distance".into(), json!(self.target_distance));
        m.insert("grad_norm".into(), json!(self.grad_norm));
        m.insert("lr".into(), json!(self.learning_rate));
        m.insert("collision_weight".into(), json!(self.collision_weight));
        m.insert("rollout_steps".into(), json!(self.rollout_steps));
        m.insert("warm_start".into(), json!(self.warm_start));
        m.insert("solver_start".into(), json!(self.solver_start));
        m.insert("optimised".into(), json!(self.optimised));
        m.insert("seconds".into(), json!(self.seconds));
        m.insert("elapsed_s".into(), json!(elapsed_s));
        m
    }
}

/// One rollout step of [`GnnTrainer::evaluate_sample`].
#[derive(Debug, Clone)]
pub struct StepRecord {
    /// The state the network saw (pinned vertices at their targets) and its previous positions.
    pub x_t: Vec<Vec3>,
    pub x_prev: Vec<Vec3>,
    /// The predicted next positions.
    pub prediction: Vec<Vec3>,
    /// Body at `t` and `t+1` (empty without a body).
    pub body_t: Vec<Vec3>,
    pub body_next: Vec<Vec3>,
    pub timestep: f64,
    pub material: crate::cloth::Material,
    /// The potential's settings and its terms at the prediction.
    pub params: PotentialParams,
    pub energy: EnergyValues,
    /// The implicit solver's minimiser of the step (when `solver_target_weight > 0`).
    pub solver_target: Option<Vec<Vec3>>,
}

/// Why [`GnnTrainer::run`] returned.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum StopReason {
    Finished,
    TimeBudget,
}

/// `summary.json`.
#[derive(Debug, Clone, Serialize)]
pub struct TrainSummary {
    pub iterations: usize,
    pub optimizer_steps: usize,
    pub elapsed_s: f64,
    pub stop: StopReason,
    /// Mean loss of the last logged window of iterations.
    pub final_loss: f64,
    pub cases: usize,
    pub garments: Vec<String>,
    pub motions: Vec<String>,
    pub version: String,
}

/// A cloth-GNN training run in progress.
pub struct GnnTrainer {
    pub config: GnnTrainConfig,
    pub gnn: ClothGnn,
    pub set: TrainingSet,
    pub state: TrainState,
    optim: ModuleOptimizer,
    run: PathBuf,
    device: Device,
    body_type: Vec<NodeType>,
}

fn adam() -> ModuleOptimizer {
    AdamConfig::new().init()
}

/// Optimiser steps taken before iteration `it`.
pub fn optimizer_steps_before(config: &GnnTrainConfig, it: usize) -> usize {
    let t = &config.train;
    (t.warmup_iterations.min(it)..it)
        .map(|i| t.roll_steps(i))
        .sum()
}

/// The global L2 norm of `grads` over `module`'s parameters; scales them down to `max_norm`
/// when it is larger (torch `clip_grad_norm_`, HOOD's clipping; 0 = no clipping).
pub fn clip_global_norm<M: burn::module::Module>(
    module: &M,
    grads: &mut GradientsParams,
    max_norm: f64,
) -> f64 {
    let norm = crate::train::spike::grad_norm_squared(module, grads).sqrt();
    if max_norm > 0.0 && norm > max_norm {
        let all = std::mem::replace(grads, GradientsParams::new());
        *grads = crate::train::spike::scale_grads(module, all, max_norm / (norm + 1e-6));
    }
    norm
}

impl GnnTrainer {
    /// A fresh run in `run` (which must not hold checkpoints) or, with `resume`, the newest
    /// checkpoint there. Builds the training set of `config.data` and its solver tracks
    /// (cached in `run/solver_states.npz`; a progress bar while they are simulated when
    /// `show_progress`).
    pub fn new(
        config: GnnTrainConfig,
        run: &Path,
        resume: bool,
        show_progress: bool,
    ) -> Result<Self> {
        if !resume && let Some(dir) = checkpoint::latest(run)? {
            return Err(already_holds(run, &dir));
        }
        let mut set = TrainingSet::build(
            &config.data,
            config.runtime.seed,
            config.model.coarse_levels,
        )?;
        let count = solver_case_indices(
            set.cases.len(),
            config.data.solver_cases,
            config.runtime.seed,
        )
        .len();
        let bar = if show_progress && count > 0 {
            crate::train::progress::bar(count as u64, "solver ")
        } else {
            indicatif::ProgressBar::hidden()
        };
        bar.set_message("start states from the implicit solver");
        add_solver_tracks(
            &mut set,
            &config.data,
            config.runtime.seed,
            Some(&run.join(SOLVER_STATES)),
            || bar.inc(1),
        )?;
        bar.finish_and_clear();
        Self::with_set(config, set, run, resume)
    }

    /// [`Self::new`] on a given training set (tests, custom data).
    pub fn with_set(
        config: GnnTrainConfig,
        set: TrainingSet,
        run: &Path,
        resume: bool,
    ) -> Result<Self> {
        if set.cases.is_empty() {
            return Err(Error::invalid("GNN training set", "no cases to train on"));
        }
        let device = crate::backend::device(config.runtime.backend)?.autodiff();
        crate::backend::init_runtime(&config.runtime, &device);
        let mut state = TrainState {
            iteration: 0,
            elapsed_s: 0.0,
            version: env!("CARGO_PKG_VERSION").into(),
            spike: Default::default(),
        };
        let mut optim = adam();
        let gnn = match (checkpoint::latest(run)?, resume) {
            (Some(dir), true) => {
                let ckpt = checkpoint::load_as(&dir, CHECKPOINT_MODEL)?;
                let path = dir.join(CHECKPOINT_MODEL);
                let gnn = ClothGnn::from_bytes(ckpt.avatar, &path, &device)?;
                same_model(&gnn, &config.model, &path, "; the checkpoint holds")?;
                optim = optim
                    .from_bytes(burn::tensor::Bytes::from_bytes_vec(ckpt.optimizer))
                    .map_err(|e| {
                        Error::format(dir.join("optimizer.bpk"), "optimizer", e.to_string())
                    })?;
                state = ckpt.state;
                tracing::info!(
                    "resuming {} at iteration {}",
                    dir.display(),
                    state.iteration
                );
                gnn
            }
            (Some(dir), false) => return Err(already_holds(run, &dir)),
            (None, _) => match &config.train.init_model {
                Some(path) => {
                    let gnn = ClothGnn::load(path, &device)?;
                    same_model(
                        &gnn,
                        &config.model,
                        path,
                        " for train.init_model; the file holds",
                    )?;
                    gnn
                }
                None => ClothGnn::new(config.model.clone(), &device)?,
            },
        };
        crate::io::create_dir(run)?;
        crate::config::save_resolved(&config, run)?;
        Ok(Self {
            config,
            gnn,
            set,
            state,
            optim,
            run: run.to_path_buf(),
            device,
            body_type: Vec::new(),
        })
    }

    pub fn run_dir(&self) -> &Path {
        &self.run
    }

    fn potential_params(&self, timestep: f64, step: usize) -> PotentialParams {
        let l = &self.config.loss;
        PotentialParams {
            dt: timestep,
            bending_rest: l.bending_rest,
            collision: CollisionParams {
                eps: l.collision_eps,
                weight: l.collision_weight(step),
            },
            friction: FrictionParams {
                mu: l.friction_mu,
                radius: l.friction_radius,
                ..FrictionParams::default()
            },
            ..PotentialParams::default()
        }
    }

    /// One iteration (module docs). A non-finite loss is an error and leaves the model as it
    /// was before the failing step (no optimiser step is taken with it).
    pub fn iterate(&mut self) -> Result<IterationStats> {
        let it = self.state.iteration;
        let (stats, _) = self.rollout(it, true)?;
        self.state.iteration += 1;
        self.state.elapsed_s += stats.seconds;
        Ok(stats)
    }

    /// The rollout of iteration `iteration`'s sample with the current model and frozen
    /// normalisers, without optimiser steps: what each step saw, predicted and scored. Leaves
    /// the trainer unchanged.
    pub fn evaluate_sample(&mut self, iteration: usize) -> Result<Vec<StepRecord>> {
        Ok(self.rollout(iteration, false)?.1)
    }

    fn rollout(&mut self, it: usize, train: bool) -> Result<(IterationStats, Vec<StepRecord>)> {
        let clock = Instant::now();
        let cfg = self.config.clone();
        let model = cfg.model.clone();
        let sample = Sample::draw(
            &self.set,
            &cfg.train,
            cfg.runtime.seed,
            it,
            (model.initial_timestep, model.regular_timestep),
        )?;
        let material = cfg.data.material.unwrap_or(sample.material);
        let warmup = it < cfg.train.warmup_iterations;
        let accumulate = train && (warmup || cfg.train.accumulate_after_warmup);
        let optimise = train && !warmup;
        let case = &self.set.cases[sample.case];
        let tg = &self.set.garments[case.garment];
        let motion = &self.set.motions[case.motion];
        let body_faces = &self.set.body_faces;
        let has_body = !body_faces.is_empty();
        let nb = motion.frames.first().map_or(0, |f| f.len());
        if self.body_type.len() != nb {
            self.body_type = vec![NodeType::Obstacle; nb];
            for &v in &model.omitted_body_vertices {
                if v < nb {
                    self.body_type[v] = NodeType::ObstacleOmit;
                }
            }
        }
        let garment_t = tg.garment.tensors(&self.device, DType::F32);
        let material_t = MaterialTensors::new(&material, &self.device, DType::F32);
        let mut step_index = optimizer_steps_before(&cfg, it);
        let (mut prev, mut pos) = (sample.prev.clone(), sample.pos.clone());
        // HOOD's collision pre-solve at a rollout's first step, against that step's body.
        if let (true, Some(first)) = (has_body, sample.steps.first()) {
            let body = &motion.frames[first.body[1]];
            let eps = model.push_eps as f32;
            collision_presolve(&mut pos, body, body_faces, eps)?;
            collision_presolve(&mut prev, body, body_faces, eps)?;
        }
        let mut velocity: Vec<Vec3> = pos.iter().zip(&prev).map(|(a, b)| *a - *b).collect();
        let mut sums = [0.0f64; 6];
        let mut total_sum = 0.0;
        let (mut target_sum, mut distance_sum) = (0.0, 0.0);
        let (energy_weight, target_weight) =
            (cfg.loss.energy_weight, cfg.loss.solver_target_weight);
        let body_faces_usize: Vec<[usize; 3]> = if target_weight > 0.0 {
            body_faces.iter().map(|f| f.map(|v| v as usize)).collect()
        } else {
            Vec::new()
        };
        let teacher = if target_weight > 0.0 {
            let flat = cfg.loss.bending_rest == BendingRest::Flat;
            Some(teacher_model(tg, &material, flat)?)
        } else {
            None
        };
        let mut grad_sum = 0.0;
        let empty: Vec<Vec3> = Vec::new();
        let no_faces: &[[u32; 3]] = &[];
        let no_types: &[NodeType] = &[];
        let mut lr = 0.0;
        let mut weight = 0.0;
        let mut records = Vec::new();
        for sf in &sample.steps {
            let body_at = |k: usize| {
                if has_body { &motion.frames[k] } else { &empty }
            };
            let (bp, bc, bn) = (
                body_at(sf.body[0]),
                body_at(sf.body[1]),
                body_at(sf.body[2]),
            );
            let target: Vec<Vec3> = match sf.target {
                Some(k) => case.cloth_frames[k].clone(),
                None => pos.clone(),
            };
            let state = StepState {
                cloth_prev: &prev,
                cloth_pos: &pos,
                cloth_target: &target,
                cloth_velocity: &velocity,
                body_prev: bp,
                body_pos: bc,
                body_next: bn,
                body_faces: if has_body {
                    body_faces.as_slice()
                } else {
                    no_faces
                },
                body_type: if has_body {
                    self.body_type.as_slice()
                } else {
                    no_types
                },
                timestep: sf.timestep as f32,
                material,
            };
            let out = if accumulate {
                self.gnn.step_accumulating(&tg.graph, &state)?
            } else {
                self.gnn.step(&tg.graph, &state)?
            };
            let params = self.potential_params(sf.timestep, step_index);
            lr = cfg.train.lr(step_index);
            weight = params.collision.weight;
            let body = has_body.then_some(LossBody {
                y_t: bc,
                y_next: bn,
                faces: body_faces,
            });
            let terms =
                prediction_potential(&garment_t, &material_t, &out, body, &params, &self.device)?;
            let values = terms.values();
            let mut loss = terms.total() * energy_weight;
            // In f64 from the terms' values (the HOOD-only loss keeps its exact figures).
            let mut total = energy_weight * values.total();
            let next_pos = tensor_rows(out.positions.clone().detach())?;
            let mut solver_x = None;
            if let Some(teacher) = &teacher {
                let x_star = solver_target(
                    teacher,
                    &tg.pinned,
                    &out.features.cloth_prev,
                    &out.features.cloth_pos,
                    &velocity,
                    &target,
                    has_body.then_some(TeacherBody {
                        y_prev: bp,
                        y_t: bc,
                        y_next: bn,
                        faces: &body_faces_usize,
                    }),
                    sf.timestep,
                )?
                .positions;
                // The output scale of a regular step, as a per-step second difference.
                let unit = self.gnn.output_unit(model.regular_timestep) as f32;
                let output_std: Vec<f32> = self
                    .gnn
                    .normalizers
                    .output
                    .std()
                    .iter()
                    .map(|s| s * unit)
                    .collect();
                let term = target_term(
                    &out,
                    &x_star,
                    &velocity,
                    &tg.pinned,
                    &output_std,
                    (model.regular_timestep / sf.timestep).powi(2),
                    &self.device,
                )?;
                let term_value = scalar(&term);
                target_sum += term_value;
                total += target_weight * term_value;
                distance_sum += free_mean_distance(&next_pos, &x_star, &tg.pinned);
                loss = loss + term * target_weight;
                solver_x = Some(x_star);
            }
            if !total.is_finite() {
                return Err(Error::invalid(
                    "GNN training loss",
                    format!(
                        "a finite potential at iteration {it} (case {}, garment {}, motion {}, frame {}), got {total}; lower train.learning_rate",
                        sample.case, tg.name, motion.name, sample.start
                    ),
                ));
            }
            for (s, v) in sums.iter_mut().zip(values.to_array()) {
                *s += v;
            }
            total_sum += total;
            let next_vel = tensor_rows(out.velocity.clone().detach())?;
            if optimise {
                let network = self.gnn.network.clone();
                let mut grads = GradientsParams::from_grads(loss.backward(), &network);
                grad_sum += clip_global_norm(&network, &mut grads, cfg.train.grad_clip);
                self.gnn.network = self.optim.step(lr, network, grads);
                step_index += 1;
            }
            records.push(StepRecord {
                x_t: out.features.cloth_pos.clone(),
                x_prev: out.features.cloth_prev.clone(),
                prediction: next_pos.clone(),
                body_t: bc.clone(),
                body_next: bn.clone(),
                timestep: sf.timestep,
                material,
                params,
                energy: values,
                solver_target: solver_x,
            });
            // `[model] settle_warm_start`: the warm step leaves the cloth at rest.
            let settled = model.settle_warm_start && sf.target.is_none();
            prev = if settled {
                next_pos.clone()
            } else {
                out.features.cloth_pos.clone()
            };
            pos = next_pos;
            velocity = if settled {
                vec![Vec3::ZERO; pos.len()]
            } else {
                next_vel
            };
        }
        let n = sample.steps.len().max(1) as f64;
        let terms = EnergyValues {
            stretching: sums[0] / n,
            bending: sums[1] / n,
            inertia: sums[2] / n,
            gravity: sums[3] / n,
            collision: sums[4] / n,
            friction: sums[5] / n,
        };
        let seconds = clock.elapsed().as_secs_f64();
        Ok((
            IterationStats {
                iteration: it,
                rollout_steps: sample.steps.len(),
                warm_start: sample.warm_start,
                solver_start: sample.solver_track.is_some(),
                optimised: optimise,
                terms,
                total: total_sum / n,
                target: target_sum / n,
                target_distance: distance_sum / n,
                grad_norm: grad_sum / n,
                learning_rate: lr,
                collision_weight: weight,
                seconds,
            },
            records,
        ))
    }

    /// Writes a checkpoint of the current state.
    pub fn checkpoint(&self) -> Result<PathBuf> {
        let optimizer = self
            .optim
            .into_bytes()
            .map_err(|e| Error::invalid("optimizer record", e.to_string()))?;
        checkpoint::save_as(
            &self.run,
            &Checkpoint {
                state: self.state.clone(),
                avatar: self.gnn.to_bytes()?,
                optimizer: optimizer.to_vec(),
            },
            self.config.train.keep_checkpoints,
            CHECKPOINT_MODEL,
        )
    }

    /// Runs to `train.iterations` (or the time budget) with logging and checkpoints, then
    /// writes `model.bpk` and `summary.json`. A failing iteration (a non-finite loss) stops the
    /// run with the newest checkpoint intact.
    pub fn run(&mut self, show_progress: bool) -> Result<TrainSummary> {
        let t = self.config.train.clone();
        let total = t.iterations;
        let mut log = MetricsLog::open(&self.run.join("metrics.jsonl"), self.state.iteration)?;
        let bar = if show_progress {
            crate::train::progress::bar(total as u64, "gnn    ")
        } else {
            indicatif::ProgressBar::hidden()
        };
        bar.set_position(self.state.iteration as u64);
        let session = Instant::now();
        let mut window: Vec<f64> = Vec::new();
        let mut stop = StopReason::Finished;
        let mut ema: Option<f64> = None;
        while self.state.iteration < total {
            if t.max_minutes > 0.0 && session.elapsed().as_secs_f64() >= 60.0 * t.max_minutes {
                stop = StopReason::TimeBudget;
                break;
            }
            let stats = match self.iterate() {
                Ok(s) => s,
                Err(e) => {
                    bar.abandon();
                    let kept = checkpoint::latest(&self.run)?
                        .map(|d| format!("; the last good checkpoint is {}", d.display()))
                        .unwrap_or_default();
                    return Err(Error::invalid("GNN training", format!("{e}{kept}")));
                }
            };
            let done = self.state.iteration;
            window.push(stats.total);
            if window.len() > t.log_every.max(20) {
                window.remove(0);
            }
            ema = Some(ema.map_or(stats.total, |e| 0.95 * e + 0.05 * stats.total));
            bar.set_position(done as u64);
            bar.set_message(format!(
                "E {:.3e} (str {:.2e} bend {:.2e} in {:.2e} col {:.2e})  {} step{}  {:.2} s/it",
                ema.unwrap_or(0.0),
                stats.terms.stretching,
                stats.terms.bending,
                stats.terms.inertia,
                stats.terms.collision,
                stats.rollout_steps,
                if stats.rollout_steps == 1 { "" } else { "s" },
                stats.seconds
            ));
            if stats.iteration.is_multiple_of(t.log_every) || done == total {
                log.write(&stats.record(self.state.elapsed_s))?;
            }
            if done.is_multiple_of(t.checkpoint_every) || done == total {
                self.checkpoint()?;
            }
        }
        if stop == StopReason::TimeBudget {
            self.checkpoint()?;
            bar.println(format!(
                "stopping at iteration {}: the {} min budget (train.max_minutes) is spent; --resume continues",
                self.state.iteration, t.max_minutes
            ));
        }
        bar.finish_with_message(format!(
            "{} of {total} iterations, {:.0} s",
            self.state.iteration, self.state.elapsed_s
        ));
        self.gnn.save(&self.run.join("model.bpk"))?;
        let summary = TrainSummary {
            iterations: self.state.iteration,
            optimizer_steps: optimizer_steps_before(&self.config, self.state.iteration),
            elapsed_s: self.state.elapsed_s,
            stop,
            final_loss: if window.is_empty() {
                f64::NAN
            } else {
                window.iter().sum::<f64>() / window.len() as f64
            },
            cases: self.set.cases.len(),
            garments: self.set.garments.iter().map(|g| g.name.clone()).collect(),
            motions: self.set.motions.iter().map(|m| m.name.clone()).collect(),
            version: env!("CARGO_PKG_VERSION").into(),
        };
        let bytes = serde_json::to_vec_pretty(&summary)
            .map_err(|e| Error::invalid("summary.json", e.to_string()))?;
        crate::io::write_atomic(&self.run.join("summary.json"), &bytes)?;
        Ok(summary)
    }
}

/// `L_target = mean_{free i, k} (s (â_ik − a*_ik) / σ_k)²` with `a* = x* − x(t) − v(t)`
/// ([`super::teacher`]), differentiable through `out.acceleration`. `s = (Δt_regular / Δt)²` measures a step's error as a physical
/// acceleration: a warm-start step (Δt = 1/3 s) moves the cloth by centimetres where a regular
/// one moves it by millimetres, and unscaled, its hundredfold errors would make up the whole
/// term.
fn target_term(
    out: &crate::cloth::gnn::GnnStepOutput,
    solver_x: &[Vec3],
    velocity: &[Vec3],
    pinned: &[usize],
    output_std: &[f32],
    scale: f64,
    device: &Device,
) -> Result<Tensor<1>> {
    let x_t = &out.features.cloth_pos;
    let n = x_t.len();
    if solver_x.len() != n || velocity.len() != n || output_std.len() != 3 {
        return Err(Error::invalid(
            "solver target",
            format!(
                "{n} cloth vertices, got {} target and {} velocity rows and {} output scales",
                solver_x.len(),
                velocity.len(),
                output_std.len()
            ),
        ));
    }
    let mut free = vec![1.0f32; n];
    for &p in pinned {
        if p < n {
            free[p] = 0.0;
        }
    }
    let free_count = free.iter().filter(|&&f| f > 0.0).count().max(1);
    let scaled: Vec<f32> = (0..n)
        .flat_map(|i| {
            let a = solver_x[i] - x_t[i] - velocity[i];
            [
                a.x / output_std[0],
                a.y / output_std[1],
                a.z / output_std[2],
            ]
        })
        .collect();
    let scale = scale as f32;
    let scaled: Vec<f32> = scaled.into_iter().map(|a| a * scale).collect();
    let target = Tensor::<2>::from_data(TensorData::new(scaled, [n, 3]), device);
    let inv_std: Vec<f32> = output_std.iter().map(|s| scale / s).collect();
    let inv_std = Tensor::<2>::from_data(TensorData::new(inv_std, [1, 3]), device);
    let mask = Tensor::<2>::from_data(TensorData::new(free.clone(), [n, 1]), device);
    let diff = (out.acceleration.clone() * inv_std - target) * mask;
    Ok((diff.clone() * diff).sum() / (3 * free_count) as f64)
}

/// Mean `|a − b|` over the vertices not in `pinned`, m.
fn free_mean_distance(a: &[Vec3], b: &[Vec3], pinned: &[usize]) -> f64 {
    let mut free = vec![true; a.len()];
    for &p in pinned {
        if p < free.len() {
            free[p] = false;
        }
    }
    let count = free.iter().filter(|&&f| f).count().max(1);
    a.iter()
        .zip(b)
        .zip(&free)
        .filter(|(_, f)| **f)
        .map(|((p, q), _)| (*p - *q).length() as f64)
        .sum::<f64>()
        / count as f64
}
