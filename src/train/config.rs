//! The training config (`configs/demo.toml`, `configs/test.toml`, the ablations): one TOML file
//! with `[runtime]`, `[data]`, `[avatar]`, `[train]`, `[loss]`, `[lr]` and `[eval]` tables.

use super::schedule::LrSchedule;
use crate::avatar::{AvatarConfig, ParamGroup};
use crate::config::{Checker, ConfigError, RuntimeConfig, Validate};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// The whole training config.
#[derive(Debug, Clone, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct TrainConfig {
    pub runtime: RuntimeConfig,
    pub data: DataConfig,
    pub avatar: AvatarConfig,
    pub train: TrainSection,
    pub loss: LossWeights,
    pub lr: LearningRates,
    pub eval: EvalSection,
}

/// Where the clothing layer's template comes from.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum ClothingSource {
    /// `garment_template.obj` in the capture folder (what `pica synth` writes).
    #[default]
    Capture,
    /// No clothing layer: the single-layer ablation (one body mesh carries everything).
    None,
    /// This OBJ, in the body's canonical (rest-pose) space.
    File(PathBuf),
    /// Cut from the full body by voting the capture's cloth masks (`[data.cut]`).
    Cut,
    /// Cut from a clothed template reconstructed from one frame's masks (loose garments,
    /// `[data.template]`, [`crate::avatar::template`]).
    Template,
}

/// `[data]`: what to read from the capture.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DataConfig {
    /// Training cameras, evenly distributed (farthest-point on view directions); the rest are
    /// held out for evaluation. 0 = every camera trains (no held-out view).
    pub train_views: usize,
    /// Image downscale folder (`2` reads `2x/`); empty = the capture's own.
    pub scale: Option<u32>,
    /// Frame range `start:end[:step]` in the capture's numbering; empty = all.
    pub frames: String,
    /// Body model npz; empty = `body_model.npz` in the capture folder.
    pub body_model: Option<PathBuf>,
    pub clothing: ClothingSource,
    /// `[data.cut]`: the mask-voting cut used when `clothing = "cut"`.
    pub cut: crate::avatar::clothing_cut::CutOptions,
    /// `[data.template]`: the clothed template used when `clothing = "template"`.
    pub template: crate::avatar::template::TemplateOptions,
    /// Background colour composited behind the avatar (the captures' background is removed: 0).
    pub background: [f32; 3],
}

impl Default for DataConfig {
    fn default() -> Self {
        Self {
            train_views: 12,
            scale: None,
            frames: String::new(),
            body_model: None,
            clothing: ClothingSource::Capture,
            cut: Default::default(),
            template: Default::default(),
            background: [0.0; 3],
        }
    }
}

/// `[train]`: the loop.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainSection {
    pub iterations: usize,
    /// Iterations between lines of `metrics.jsonl`.
    pub log_every: usize,
    /// Iterations between held-out evaluations (0 = only at the end).
    pub eval_every: usize,
    /// Iterations between PNG snapshots of a held-out view (0 = none).
    pub snapshot_every: usize,
    /// Iterations between checkpoints (0 = only at the end).
    pub checkpoint_every: usize,
    /// Checkpoints kept on disk (the newest ones).
    pub keep_checkpoints: usize,
    /// Stop (with a checkpoint) once training has taken this many minutes in all, resumed
    /// sessions included; 0 = no limit. The learning-rate schedule still spans `iterations`.
    pub max_minutes: f64,
    /// Clip the global gradient norm to this many times its moving average over the previous
    /// iterations (a guard against the one-step shocks Adam amplifies, `super::spike`); 0 = off.
    pub clip_spikes: f64,
}

impl Default for TrainSection {
    fn default() -> Self {
        Self {
            iterations: 3000,
            log_every: 10,
            eval_every: 500,
            snapshot_every: 250,
            checkpoint_every: 500,
            keep_checkpoints: 2,
            max_minutes: 0.0,
            clip_spikes: 0.0,
        }
    }
}

/// `[loss]`: the weights of PICA's loss terms (§3.3); 0 disables a term.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LossWeights {
    pub mse: f64,
    /// λ_ssim on `1 − SSIM` (3DGS protocol).
    pub ssim: f64,
    /// λ_lpips on LPIPS-AlexNet (needs `assets/lpips/alex.npz` or `lpips_weights`).
    pub lpips: f64,
    /// Iteration from which LPIPS is added (it costs more than the rest of the loss).
    pub lpips_start: usize,
    /// LPIPS weights file; empty = the shipped `assets/lpips/alex.npz`.
    pub lpips_weights: Option<PathBuf>,
    pub mask: f64,
    /// λ_seg on the clothing-segmentation BCE (needs cloth masks; ignored without them).
    pub seg: f64,
    /// λ_opac on the opacity sparsity term.
    pub opacity: f64,
    pub laplacian: f64,
    pub normal: f64,
    pub collision: f64,
    pub distance: f64,
    /// λ on the clothing's edge strain against its canonical rest lengths (pica's addition,
    /// [`crate::avatar::regularizers`]); 0 (off) by default.
    pub strain: f64,
}

impl Default for LossWeights {
    fn default() -> Self {
        Self {
            mse: 1.0,
            ssim: 0.2,
            lpips: 0.0,
            lpips_start: 0,
            lpips_weights: None,
            mask: 0.5,
            seg: 0.05,
            opacity: 0.001,
            laplacian: 1.0,
            normal: 0.01,
            collision: 1000.0,
            distance: 1.0,
            strain: 0.0,
        }
    }
}

/// `[lr]`: Adam learning rates per parameter group and their schedule.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LearningRates {
    pub vertices: f64,
    pub offsets: f64,
    pub scales: f64,
    pub opacity: f64,
    pub features: f64,
    pub deformer: f64,
    pub color: f64,
    pub body_params: f64,
    pub skinning: f64,
    pub embedding: f64,
    pub schedule: LrSchedule,
}

impl Default for LearningRates {
    fn default() -> Self {
        Self {
            vertices: 1e-4,
            offsets: 1e-4,
            scales: 5e-3,
            opacity: 5e-2,
            features: 5e-3,
            deformer: 1e-4,
            color: 1e-3,
            body_params: 1e-4,
            skinning: 1e-3,
            embedding: 1e-3,
            schedule: LrSchedule::default(),
        }
    }
}

impl LearningRates {
    /// The base learning rate of `group`.
    pub fn base(&self, group: ParamGroup) -> f64 {
        match group {
            ParamGroup::Vertices => self.vertices,
            ParamGroup::Offsets => self.offsets,
            ParamGroup::Scales => self.scales,
            ParamGroup::Opacity => self.opacity,
            ParamGroup::Features => self.features,
            ParamGroup::Deformer => self.deformer,
            ParamGroup::Color => self.color,
            ParamGroup::BodyParams => self.body_params,
            ParamGroup::Skinning => self.skinning,
            ParamGroup::Embedding => self.embedding,
        }
    }
}

/// Evaluation protocol for held-out views.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Protocol {
    /// 3DGS style: full images over the background, SSIM with an 11×11 Gaussian window, PSNR of
    /// the whole frame, LPIPS-AlexNet.
    #[default]
    Gs3d,
    /// ActorsHQ / HumanRF official: PSNR over the foreground mask, scikit-image SSIM on uint8
    /// crops of the mask's bounding box, LPIPS-AlexNet on the crops.
    Actorshq,
}

/// `[eval]`: periodic and final evaluation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EvalSection {
    pub protocol: Protocol,
    /// Training frames evaluated: every `frame_step`-th.
    pub frame_step: usize,
    /// Held-out views used by the periodic evaluation during training.
    pub periodic_views: usize,
    /// Compute LPIPS in evaluations (slower).
    pub lpips: bool,
    /// Side-by-side PNGs written by `pica eval` (ground truth | render | error | label).
    pub images: usize,
    /// Novel-view cameras: 0 = every held-out camera of the run's split; `n > 0` = only those
    /// that an `n`-camera even split ([`crate::capture::split::farthest_point_views`]) would also
    /// hold out. The even splits are nested (12 ⊂ 25 ⊂ 40), so runs with different
    /// `data.train_views` are scored on the same cameras when they share `n ≥` their view count.
    pub held_out_of: usize,
}

impl Default for EvalSection {
    fn default() -> Self {
        Self {
            protocol: Protocol::Gs3d,
            frame_step: 5,
            periodic_views: 4,
            lpips: true,
            images: 8,
            held_out_of: 0,
        }
    }
}

impl Validate for TrainConfig {
    fn validate(&self, check: &mut Checker) -> Result<(), ConfigError> {
        check.nested("runtime", &self.runtime)?;
        check.nested("data", &self.data)?;
        check.nested("avatar", &self.avatar)?;
        check.nested("train", &self.train)?;
        check.nested("loss", &self.loss)?;
        check.nested("lr", &self.lr)?;
        check.nested("eval", &self.eval)
    }
}

impl Validate for DataConfig {
    fn validate(&self, check: &mut Checker) -> Result<(), ConfigError> {
        check.range("train_views", self.train_views, 0, 10_000)?;
        if let Some(s) = self.scale
            && ![1, 2, 4].contains(&s)
        {
            return Err(check.error("scale", "1, 2 or 4", s));
        }
        if !self.frames.is_empty() {
            self.frames
                .parse::<crate::capture::FrameRange>()
                .map_err(|e| {
                    check.error(
                        "frames",
                        "start:end[:step]",
                        format!("{:?} ({e})", self.frames),
                    )
                })?;
        }
        for (i, c) in self.background.iter().enumerate() {
            check.range(&format!("background[{i}]"), *c, 0.0, 1.0)?;
        }
        check.nested("cut", &self.cut)?;
        check.nested("template", &self.template)?;
        Ok(())
    }
}

impl Validate for TrainSection {
    fn validate(&self, check: &mut Checker) -> Result<(), ConfigError> {
        check.range("iterations", self.iterations, 1, 10_000_000)?;
        check.range("log_every", self.log_every, 1, 10_000_000)?;
        check.range("keep_checkpoints", self.keep_checkpoints, 1, 1000)?;
        check.range("max_minutes", self.max_minutes, 0.0, 1e7)?;
        check.range("clip_spikes", self.clip_spikes, 0.0, 1e6)
    }
}

impl Validate for LossWeights {
    fn validate(&self, check: &mut Checker) -> Result<(), ConfigError> {
        for (k, v) in [
            ("mse", self.mse),
            ("ssim", self.ssim),
            ("lpips", self.lpips),
            ("mask", self.mask),
            ("seg", self.seg),
            ("opacity", self.opacity),
            ("laplacian", self.laplacian),
            ("normal", self.normal),
            ("collision", self.collision),
            ("distance", self.distance),
            ("strain", self.strain),
        ] {
            check.range(k, v, 0.0, 1e9)?;
        }
        Ok(())
    }
}

impl Validate for LearningRates {
    fn validate(&self, check: &mut Checker) -> Result<(), ConfigError> {
        for (k, v) in [
            ("vertices", self.vertices),
            ("offsets", self.offsets),
            ("scales", self.scales),
            ("opacity", self.opacity),
            ("features", self.features),
            ("deformer", self.deformer),
            ("color", self.color),
            ("body_params", self.body_params),
            ("skinning", self.skinning),
            ("embedding", self.embedding),
        ] {
            check.range(k, v, 0.0, 10.0)?;
        }
        check.range(
            "schedule.final_fraction",
            self.schedule.final_fraction,
            1e-6,
            1.0,
        )
    }
}

impl Validate for EvalSection {
    fn validate(&self, check: &mut Checker) -> Result<(), ConfigError> {
        check.range("frame_step", self.frame_step, 1, 100_000)?;
        check.range("periodic_views", self.periodic_views, 0, 10_000)?;
        check.range("held_out_of", self.held_out_of, 0, 10_000)
    }
}
