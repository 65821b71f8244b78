//! `configs/gnn-train.toml`: the self-supervised training of the cloth GNN (HOOD's recipe,
//! research note `anchor-hood.md` §4–5), as `[runtime]`, `[model]`, `[train]`, `[data]` and
//! `[loss]` tables.

use crate::cloth::MATERIAL_RANGES;
use crate::cloth::energy::BendingRest;
use crate::cloth::gnn::GnnConfig;
use crate::config::{Checker, ConfigError, RuntimeConfig, Validate};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// The whole training config.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GnnTrainConfig {
    pub runtime: RuntimeConfig,
    pub model: GnnConfig,
    pub train: GnnTrainSection,
    pub data: GnnDataConfig,
    pub loss: GnnLossConfig,
}

impl Default for GnnTrainConfig {
    fn default() -> Self {
        Self {
            runtime: RuntimeConfig::default(),
            model: GnnConfig::cpu(32),
            train: GnnTrainSection::default(),
            data: GnnDataConfig::default(),
            loss: GnnLossConfig::default(),
        }
    }
}

impl Validate for GnnTrainConfig {
    fn validate(&self, check: &mut Checker) -> Result<(), ConfigError> {
        check.nested("runtime", &self.runtime)?;
        check.nested("model", &self.model)?;
        check.nested("train", &self.train)?;
        check.nested("data", &self.data)?;
        check.nested("loss", &self.loss)
    }
}

/// `[train]`: the optimisation (HOOD `runners/postcvpr.py`, research note §5.2–5.4).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GnnTrainSection {
    /// Iterations (one sample each, rolled out for the curriculum's number of steps).
    pub iterations: usize,
    /// Adam learning rate (HOOD 5e-5).
    pub learning_rate: f64,
    /// HOOD's schedule `lr · (0.5^(step / decay_steps) + lr_floor)`, stepped per optimiser step.
    pub decay_steps: usize,
    pub lr_floor: f64,
    /// Global gradient-norm clip (HOOD 1.0; 0 = off).
    pub grad_clip: f64,
    /// First iterations that only accumulate the normalisers (no optimiser step; HOOD 100).
    pub warmup_iterations: usize,
    /// Rollout curriculum `steps = min(1 + it / increase_roll_every, roll_max)` (HOOD 5000, 5).
    pub increase_roll_every: usize,
    pub roll_max: usize,
    /// Gaussian noise σ on the free cloth vertices' `pos` and `prev`, m (HOOD 3e-3).
    pub noise: f64,
    /// Probability of the zero-velocity warm start (Δt = 1/3, static body) on the first rollout
    /// step while the curriculum is at 1 step (HOOD ½; always once it is longer).
    pub warm_start_probability: f64,
    /// Share of samples that start from a state of the implicit solver (`[data] solver_cases`;
    /// a regular step with the solver's velocity, never a warm start) instead of the LBS garment.
    pub solver_start_probability: f64,
    /// Normalisers keep accumulating after the warm-up (HOOD, up to 10⁶ accumulations) or
    /// freeze at its end.
    pub accumulate_after_warmup: bool,
    /// Checkpoint every this many iterations (and at the end, on a stop, on Ctrl-C-free errors).
    pub checkpoint_every: usize,
    pub keep_checkpoints: usize,
    /// Log one `metrics.jsonl` record every this many iterations.
    pub log_every: usize,
    /// Stop (with a checkpoint) after this many minutes of training in this process; 0 = none.
    pub max_minutes: f64,
    /// A model (`.bpk`) whose weights and normalisers a fresh run starts from instead of random
    /// weights (fine-tuning; its `[model]` must equal the run's). Empty: random (HOOD).
    pub init_model: Option<PathBuf>,
}

impl Default for GnnTrainSection {
    fn default() -> Self {
        Self {
            iterations: 20_000,
            learning_rate: 2e-4,
            decay_steps: 50_000,
            lr_floor: 0.01,
            grad_clip: 1.0,
            warmup_iterations: 100,
            increase_roll_every: 5_000,
            roll_max: 5,
            noise: 3e-3,
            warm_start_probability: 0.5,
            solver_start_probability: 0.5,
            accumulate_after_warmup: true,
            checkpoint_every: 200,
            keep_checkpoints: 3,
            log_every: 10,
            max_minutes: 0.0,
            init_model: None,
        }
    }
}

impl Validate for GnnTrainSection {
    fn validate(&self, check: &mut Checker) -> Result<(), ConfigError> {
        check.range("iterations", self.iterations, 1, 100_000_000)?;
        check.positive("learning_rate", self.learning_rate)?;
        check.range("decay_steps", self.decay_steps, 1, usize::MAX)?;
        check.range("lr_floor", self.lr_floor, 0.0, 1.0)?;
        check.range("grad_clip", self.grad_clip, 0.0, 1e12)?;
        check.range(
            "increase_roll_every",
            self.increase_roll_every,
            1,
            usize::MAX,
        )?;
        check.range("roll_max", self.roll_max, 1, 64)?;
        check.range("noise", self.noise, 0.0, 0.1)?;
        check.range(
            "warm_start_probability",
            self.warm_start_probability,
            0.0,
            1.0,
        )?;
        check.range(
            "solver_start_probability",
            self.solver_start_probability,
            0.0,
            1.0,
        )?;
        check.range("checkpoint_every", self.checkpoint_every, 1, usize::MAX)?;
        check.range("keep_checkpoints", self.keep_checkpoints, 1, 1000)?;
        check.range("log_every", self.log_every, 1, usize::MAX)?;
        check.range("max_minutes", self.max_minutes, 0.0, 1e7)
    }
}

/// A family of training garments.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum GarmentFamily {
    /// The synthetic capture's flared skirt (`synth::capture::flared`), random length and flare.
    Skirt,
    /// The synthetic capture's sleeveless top (`synth::capture::top`), random hem and flare.
    Top,
}

impl GarmentFamily {
    pub fn name(self) -> &'static str {
        match self {
            GarmentFamily::Skirt => "skirt",
            GarmentFamily::Top => "top",
        }
    }
}

/// `[data]`: bodies, motions and garments of the training samples (no SMPL or AMASS needed).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GnnDataConfig {
    /// The body model (the shipped CC0 body by default).
    pub body: PathBuf,
    /// Decimate the body to about this many faces first (QEM, as `pica synth`'s
    /// `subject.body_faces`, so the GNN sees the body density of the captures); 0 keeps it.
    pub body_faces: usize,
    /// Body shapes: the rest body plus `shapes − 1` with random shape coefficients.
    pub shapes: usize,
    /// Coefficients drawn uniformly in `[−beta_scale, beta_scale]` (HOOD: `U(−3, 3)` on SMPL).
    pub beta_scale: f64,
    /// Procedural motions (`synth::motion` kinds) of the training samples.
    pub motions: Vec<String>,
    /// Frames of each motion (30 fps).
    pub motion_frames: usize,
    /// Amplitude and speed multipliers of the motions, one pair per motion variant.
    pub amplitudes: Vec<f64>,
    /// Garment families and variants per family and body shape.
    pub garments: Vec<GarmentFamily>,
    pub variants: usize,
    /// Mesh resolution of the procedural garments: vertices around, rows down.
    pub segments: usize,
    pub rows: usize,
    /// Waistband: vertices within this height of the garment's top are pinned to the body, m.
    pub pin_band: f64,
    /// Kernel width of the garments' smoothed skinning weights, m (0 = nearest body vertex).
    pub skinning_sigma: f64,
    /// A fixed material for every sample instead of HOOD's random ρ (a known fabric, tests).
    pub material: Option<crate::cloth::Material>,
    /// Cases also simulated once by the implicit solver, drawn at random from the cases (0 =
    /// none): start states with contact ([`super::solver_states`]).
    pub solver_cases: usize,
    /// Static-body frames a solver track settles for before its first frame.
    pub solver_settle_frames: usize,
}

impl Default for GnnDataConfig {
    fn default() -> Self {
        Self {
            body: PathBuf::from("assets/body/makehuman-demo.npz"),
            body_faces: 5000,
            shapes: 3,
            beta_scale: 1.5,
            motions: ["walk", "arms", "twist", "turn"].map(String::from).to_vec(),
            motion_frames: 90,
            amplitudes: vec![0.7, 1.0, 1.25],
            garments: vec![GarmentFamily::Skirt, GarmentFamily::Top],
            variants: 2,
            segments: 48,
            rows: 14,
            pin_band: 0.01,
            skinning_sigma: 0.05,
            material: None,
            solver_cases: 48,
            solver_settle_frames: 10,
        }
    }
}

impl Validate for GnnDataConfig {
    fn validate(&self, check: &mut Checker) -> Result<(), ConfigError> {
        if self.body.as_os_str().is_empty() {
            return Err(check.error("body", "a body model .npz path", "\"\""));
        }
        if self.body_faces != 0 {
            check.range("body_faces", self.body_faces, 100, 10_000_000)?;
        }
        check.range("shapes", self.shapes, 1, 64)?;
        check.range("beta_scale", self.beta_scale, 0.0, 10.0)?;
        if self.motions.is_empty() {
            return Err(check.error("motions", "at least one motion kind", "[]"));
        }
        for m in &self.motions {
            if m.parse::<crate::synth::motion::MotionKind>().is_err() {
                return Err(check.error(
                    "motions",
                    "motion kinds (walk, arms, twist, squat, turn, train, heldout)",
                    m,
                ));
            }
        }
        check.range("motion_frames", self.motion_frames, 16, 100_000)?;
        if self.amplitudes.is_empty() {
            return Err(check.error("amplitudes", "at least one amplitude", "[]"));
        }
        for &a in &self.amplitudes {
            check.range("amplitudes", a, 0.05, crate::synth::motion::MAX_AMPLITUDE)?;
        }
        if self.garments.is_empty() {
            return Err(check.error("garments", "at least one garment family", "[]"));
        }
        check.range("variants", self.variants, 1, 64)?;
        check.range("segments", self.segments, 6, 1024)?;
        check.range("rows", self.rows, 1, 1024)?;
        check.range("pin_band", self.pin_band, 0.0, 0.2)?;
        check.range("skinning_sigma", self.skinning_sigma, 0.0, 0.5)?;
        check.range("solver_cases", self.solver_cases, 0, 100_000)?;
        check.range("solver_settle_frames", self.solver_settle_frames, 0, 10_000)?;
        if let Some(m) = &self.material
            && let Err(e) = m.validate()
        {
            return Err(check.error("material", "density, lame_mu, lame_lambda, bending > 0", e));
        }
        Ok(())
    }
}

/// `[loss]`: the incremental potential the predictions are scored with (research note §4).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GnnLossConfig {
    /// Collision weight: `weight_start` until `ramp_start`, then linear to `weight_max` over
    /// `ramp_iterations` optimiser steps (HOOD 5e3 → 5e5 from 50k over 100k).
    pub collision_weight_start: f64,
    pub collision_weight_max: f64,
    pub collision_ramp_start: usize,
    pub collision_ramp_iterations: usize,
    /// Collision margin ε, m (HOOD 2e-3).
    pub collision_eps: f64,
    /// Friction coefficient μ and radius, m.
    pub friction_mu: f64,
    pub friction_radius: f64,
    /// Rest angles of the bending energy.
    pub bending_rest: BendingRest,
    /// Weight of HOOD's loss, the incremental potential at the prediction (J; HOOD 1).
    pub energy_weight: f64,
    /// Weight of the solver-minimiser term ([`super::teacher`]): the mean squared normalised
    /// distance of the predicted acceleration to the one that reaches the implicit solver's
    /// minimiser of the same step (0 = off, HOOD).
    pub solver_target_weight: f64,
}

impl Default for GnnLossConfig {
    fn default() -> Self {
        Self {
            collision_weight_start: 5e3,
            collision_weight_max: 5e5,
            collision_ramp_start: 2_000,
            collision_ramp_iterations: 8_000,
            collision_eps: 2e-3,
            friction_mu: 0.5,
            friction_radius: 3e-3,
            bending_rest: BendingRest::RestMesh,
            energy_weight: 1.0,
            solver_target_weight: 0.0,
        }
    }
}

impl Validate for GnnLossConfig {
    fn validate(&self, check: &mut Checker) -> Result<(), ConfigError> {
        check.range(
            "collision_weight_start",
            self.collision_weight_start,
            0.0,
            1e12,
        )?;
        check.range("collision_weight_max", self.collision_weight_max, 0.0, 1e12)?;
        check.range(
            "collision_ramp_iterations",
            self.collision_ramp_iterations,
            1,
            usize::MAX,
        )?;
        check.positive("collision_eps", self.collision_eps)?;
        check.range("friction_mu", self.friction_mu, 0.0, 10.0)?;
        check.range("friction_radius", self.friction_radius, 0.0, 1.0)?;
        check.range("energy_weight", self.energy_weight, 0.0, 1e12)?;
        check.range("solver_target_weight", self.solver_target_weight, 0.0, 1e12)?;
        if self.energy_weight == 0.0 && self.solver_target_weight == 0.0 {
            return Err(check.error(
                "energy_weight",
                "energy_weight or solver_target_weight above 0",
                "both 0 (nothing to train on)",
            ));
        }
        Ok(())
    }
}

impl GnnLossConfig {
    /// The collision weight after `step` optimiser steps.
    pub fn collision_weight(&self, step: usize) -> f64 {
        let s = step.saturating_sub(self.collision_ramp_start) as f64
            / self.collision_ramp_iterations.max(1) as f64;
        let s = s.clamp(0.0, 1.0);
        self.collision_weight_start + s * (self.collision_weight_max - self.collision_weight_start)
    }
}

impl GnnTrainSection {
    /// HOOD's learning rate after `step` optimiser steps.
    pub fn lr(&self, step: usize) -> f64 {
        self.learning_rate * (0.5f64.powi((step / self.decay_steps) as i32) + self.lr_floor)
    }

    /// Rollout steps of iteration `it`.
    pub fn roll_steps(&self, it: usize) -> usize {
        (1 + it / self.increase_roll_every).min(self.roll_max)
    }
}

/// HOOD's material sampling (research note §4.7): density and λ uniform, μ and k log-uniform,
/// within [`MATERIAL_RANGES`]; `u` are four uniforms in [0, 1).
pub fn sample_material(u: [f64; 4]) -> crate::cloth::Material {
    let lin = |(a, b): (f32, f32), t: f64| (a as f64 + t * (b as f64 - a as f64)) as f32;
    let log = |(a, b): (f32, f32), t: f64| {
        ((a as f64).ln() + t * ((b as f64).ln() - (a as f64).ln())).exp() as f32
    };
    crate::cloth::Material {
        density: lin(MATERIAL_RANGES[0], u[0]),
        lame_mu: log(MATERIAL_RANGES[1], u[1]),
        lame_lambda: lin(MATERIAL_RANGES[2], u[2]),
        bending: log(MATERIAL_RANGES[3], u[3]),
    }
}
