//! `pica synth` configuration: one TOML file (`configs/synth-demo.toml`, `configs/synth-tiny.toml`)
//! with a table per pipeline stage. Unknown keys are rejected, ranges are checked on load
//! ([`Validate`]), and every error names the file and the dotted key.

use crate::capture::RgbFormat;
use crate::cloth::Material;
use crate::cloth::solver::SolverConfig;
use crate::config::{Checker, ConfigError, RuntimeConfig, Validate};
use crate::synth::motion::{MAX_AMPLITUDE, MAX_SPEED, MotionKind};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The embedded default configuration (`configs/synth-demo.toml`).
pub const DEMO_CONFIG: &str = include_str!("../../../configs/synth-demo.toml");

/// The whole `pica synth` config.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct SynthConfig {
    /// Threads and the seed of the body-parameter noise.
    pub runtime: RuntimeConfig,
    pub subject: SubjectConfig,
    pub garment: GarmentConfig,
    pub motion: MotionConfig,
    pub cloth: ClothConfig,
    pub cameras: CameraRigConfig,
    pub render: RenderConfig,
    pub heldout: HeldoutConfig,
    pub noise: NoiseConfig,
}

/// `[subject]`: the body, its decimation, the garment and the appearance.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SubjectConfig {
    /// Body model `.npz` (relative paths: to the working directory).
    pub body: PathBuf,
    /// Decimate the body to about this many faces (QEM); 0 keeps the model as it is.
    pub body_faces: usize,
    /// Linear RGB of the skin.
    pub skin: [f32; 3],
    /// Linear RGB of the underwear band (hips to upper thighs).
    pub underwear: [f32; 3],
    /// Texture resolution (texels per side).
    pub texture_size: usize,
    /// Body shape: coefficients `β` of the body model's shape directions (`shapedirs`, in
    /// their order; the shipped MakeHuman bodies have 4: gender, weight, muscle, height, ±1
    /// about MakeHuman's extremes). The subject is the shaped body `v_template + Σ_s β_s S_s`
    /// in every frame (its joints regressed from it): the written body parameters carry
    /// these betas, and the garment is fitted to (or, for an OBJ, moved with) the shaped rest
    /// body. Finite values, at most as many as the model has directions; missing ones are 0,
    /// and the default (empty) is the unshaped template.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub betas: Vec<f32>,
}

impl Default for SubjectConfig {
    fn default() -> Self {
        Self {
            body: PathBuf::from("assets/body/makehuman-demo.npz"),
            body_faces: 5000,
            skin: [0.80, 0.58, 0.46],
            underwear: [0.12, 0.14, 0.30],
            texture_size: 256,
            betas: Vec::new(),
        }
    }
}

/// Which garment the subject wears.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum GarmentKind {
    /// A garment OBJ with UVs (`path`), e.g. the CC0 helper skirt.
    Obj,
    /// The procedural flared skirt fitted to the body ([`super::flared`]).
    Flared,
    /// The procedural sleeveless top fitted to the torso ([`super::top`]).
    Top,
}

/// `[garment]`: the garment and its texture.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GarmentConfig {
    pub kind: GarmentKind,
    /// `kind = "obj"`: the OBJ in the body's rest space, with UVs (the cloth's rest shape).
    pub path: PathBuf,
    /// `kind = "flared"`: waistband height above the hip joints, metres.
    pub waist_above_hips: f64,
    /// `kind = "flared"`: hem height as a fraction of the hip-to-knee drop below the hips.
    pub hem: f64,
    /// `kind = "top"`: top edge height below the armpit level (where the arms leave the
    /// torso), metres; positive keeps the arms clear of the top edge.
    pub top_below_armpits: f64,
    /// `kind = "top"`: hem height below the hip joints, metres.
    pub hem_below_hips: f64,
    /// `kind = "top"`: extra hem radius over the straight hang, metres (0: the top hangs
    /// straight; a flared top's hem reaches the hands of an A-pose body).
    pub top_flare: f64,
    /// `kind = "flared"`: extra hem radius over the straight hang, metres.
    pub flare: f64,
    /// `kind = "flared"` or `"top"`: gap between the garment and the rest body, metres.
    pub clearance: f64,
    /// `kind = "flared"` or `"top"`: vertices around and rings down (`rows + 1` rings).
    pub segments: usize,
    pub rows: usize,
    /// Base and accent colours of the texture (stripes, checker band, logo), linear RGB.
    pub base: [f32; 3],
    pub accent: [f32; 3],
}

impl Default for GarmentConfig {
    fn default() -> Self {
        Self {
            kind: GarmentKind::Flared,
            path: PathBuf::from("assets/garments/skirt.obj"),
            waist_above_hips: 0.08,
            hem: 0.8,
            top_below_armpits: 0.04,
            hem_below_hips: 0.06,
            top_flare: 0.0,
            flare: 0.08,
            clearance: 0.008,
            segments: 48,
            rows: 14,
            base: [0.70, 0.16, 0.14],
            accent: [0.95, 0.80, 0.25],
        }
    }
}

impl Validate for GarmentConfig {
    fn validate(&self, check: &mut Checker) -> Result<(), ConfigError> {
        if self.kind == GarmentKind::Obj && self.path.as_os_str().is_empty() {
            return Err(check.error("path", "a garment .obj path", "\"\""));
        }
        check.range("waist_above_hips", self.waist_above_hips, -0.5, 1.0)?;
        check.range("hem", self.hem, 0.05, 2.0)?;
        check.range("top_below_armpits", self.top_below_armpits, 0.0, 0.5)?;
        check.range("hem_below_hips", self.hem_below_hips, 0.0, 0.6)?;
        check.range("top_flare", self.top_flare, 0.0, 0.3)?;
        check.range("flare", self.flare, 0.0, 1.0)?;
        check.range("clearance", self.clearance, 0.0, 0.1)?;
        check.range("segments", self.segments, 6, 1024)?;
        check.range("rows", self.rows, 1, 1024)?;
        check_colour(check, "base", self.base)?;
        check_colour(check, "accent", self.accent)
    }
}

/// `[motion]`: the training and held-out motions ([`crate::synth::motion::generate`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MotionConfig {
    /// The training sequence: a motion kind name (`train`, `walk`, `arms`, …) or a motion file
    /// ending in `.npz` (AMASS, Animatable Gaussians' `smpl_params.npz` or a pica motion file,
    /// read as `pica animate --motion` reads it; see [`MotionSource`]).
    pub train: String,
    pub train_frames: usize,
    /// The held-out sequence, the same way (`heldout`, `squat`, … or a file).
    pub heldout: String,
    pub heldout_frames: usize,
    pub fps: f64,
    pub amplitude: f64,
    pub speed: f64,
    pub ease_frames: usize,
    /// Walk on the spot instead of travelling forward.
    pub in_place: bool,
}

impl Default for MotionConfig {
    fn default() -> Self {
        Self {
            train: "train".into(),
            train_frames: 60,
            heldout: "heldout".into(),
            heldout_frames: 30,
            fps: 30.0,
            amplitude: 1.0,
            speed: 1.0,
            ease_frames: crate::synth::motion::DEFAULT_EASE_FRAMES,
            in_place: false,
        }
    }
}

impl MotionConfig {
    pub fn train_source(&self) -> crate::Result<MotionSource> {
        MotionSource::parse(&self.train)
    }
    pub fn heldout_source(&self) -> crate::Result<MotionSource> {
        MotionSource::parse(&self.heldout)
    }
}

/// Where a synthetic capture's motion comes from.
///
/// A file's motion is made to start like the procedural ones: its first frame is moved to stand
/// over the origin (its horizontal root translation subtracted from every frame), the subject's
/// betas replace the file's, and `ease_frames` lead-in frames take the body from the rest pose
/// (where the garment is built and settled) to the file's first pose — every rotation's axis
/// angle and the translation scaled by the smoothstep ease, the geodesic from the identity. The
/// lead-in is simulated but not written; `in_place`, `amplitude` and `speed` apply to the
/// procedural kinds only, and the file's frame rate, when it has one, must be `motion.fps`.
#[derive(Debug, Clone, PartialEq)]
pub enum MotionSource {
    Kind(MotionKind),
    File(std::path::PathBuf),
}

impl MotionSource {
    /// A kind name, or a path ending in `.npz` (any case).
    pub fn parse(text: &str) -> crate::Result<Self> {
        if text.to_ascii_lowercase().ends_with(".npz") {
            return Ok(Self::File(text.into()));
        }
        text.parse().map(Self::Kind)
    }

    /// The kind's name or the file's path, for reports.
    pub fn name(&self) -> String {
        match self {
            Self::Kind(k) => k.name().to_string(),
            Self::File(p) => p.display().to_string(),
        }
    }
}

/// `[cloth]`: the implicit solver run on the posed body.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ClothConfig {
    /// Pin every garment vertex within this height (m) of its highest vertex (the waistband).
    pub pin_top: f64,
    /// Frames simulated on the static rest body before the motion starts (not written).
    pub settle_frames: usize,
    /// The known material ρ (HOOD's defaults for absent keys).
    pub material: MaterialConfig,
    /// Solver settings (HOOD's defaults when absent).
    pub solver: SolverConfig,
}

impl Default for ClothConfig {
    fn default() -> Self {
        Self {
            pin_top: 0.01,
            settle_frames: 10,
            material: MaterialConfig::default(),
            solver: SolverConfig::default(),
        }
    }
}

/// `[cloth.material]`: ρ, each key defaulting to HOOD's value ([`Material::default`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MaterialConfig {
    /// Area density, kg/m².
    pub density: f32,
    /// Lamé μ, Pa.
    pub lame_mu: f32,
    /// Lamé λ, Pa.
    pub lame_lambda: f32,
    /// Bending stiffness, N·m.
    pub bending: f32,
}

impl Default for MaterialConfig {
    fn default() -> Self {
        let m = Material::default();
        Self {
            density: m.density,
            lame_mu: m.lame_mu,
            lame_lambda: m.lame_lambda,
            bending: m.bending,
        }
    }
}

impl MaterialConfig {
    pub fn material(&self) -> Material {
        Material {
            density: self.density,
            lame_mu: self.lame_mu,
            lame_lambda: self.lame_lambda,
            bending: self.bending,
        }
    }
}

/// `[cameras]`: rings of cameras at several elevations, aimed at the subject.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraRigConfig {
    pub count: usize,
    pub width: u32,
    pub height: u32,
    /// Focal length divided by the image width (calibration.csv's `fx`).
    pub focal: f64,
    /// Elevation of each ring above the aim point, degrees (cameras split evenly over rings).
    pub elevations_deg: Vec<f64>,
    /// Ring radius in metres; 0 fits the subject's whole trajectory into every view.
    pub distance: f64,
    /// With `distance = 0`: the bounding sphere is scaled by this before fitting.
    pub margin: f64,
}

impl Default for CameraRigConfig {
    fn default() -> Self {
        Self {
            count: 24,
            width: 256,
            height: 256,
            focal: 1.2,
            elevations_deg: vec![-5.0, 20.0, 45.0],
            distance: 0.0,
            margin: 1.08,
        }
    }
}

/// `[render]`: the ground-truth rasterizer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RenderConfig {
    /// Samples per pixel side (2–4).
    pub supersample: u32,
    /// `png` (lossless) or `jpg` (as ActorsHQ).
    pub format: String,
}

impl Default for RenderConfig {
    fn default() -> Self {
        Self {
            supersample: 3,
            format: "png".into(),
        }
    }
}

impl RenderConfig {
    pub fn rgb_format(&self) -> crate::Result<RgbFormat> {
        match self.format.as_str() {
            "png" => Ok(RgbFormat::Png),
            "jpg" | "jpeg" => Ok(RgbFormat::Jpeg),
            other => Err(crate::Error::invalid(
                "render.format",
                format!("`png` or `jpg`, got `{other}`"),
            )),
        }
    }
}

/// `[heldout]`: which cameras render the held-out motion.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HeldoutConfig {
    /// Evenly spread cameras (farthest-point on view directions) of the rig.
    pub cameras: usize,
}

impl Default for HeldoutConfig {
    fn default() -> Self {
        Self { cameras: 6 }
    }
}

/// `[noise]`: Gaussian noise on the written (not the ground-truth) body parameters, to mimic
/// imperfect fits.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct NoiseConfig {
    /// Standard deviation of every axis-angle component (root and body joints), radians.
    pub pose_std: f64,
    /// Standard deviation of every translation component, metres.
    pub transl_std: f64,
}

fn check_colour(check: &Checker, key: &str, c: [f32; 3]) -> Result<(), ConfigError> {
    if c.iter()
        .any(|v| !(v.is_finite() && (0.02..=1.0).contains(v)))
    {
        return Err(check.error(
            key,
            "three linear RGB values in [0.02, 1]",
            format!("{c:?}"),
        ));
    }
    Ok(())
}

impl Validate for SubjectConfig {
    fn validate(&self, check: &mut Checker) -> Result<(), ConfigError> {
        if self.body.as_os_str().is_empty() {
            return Err(check.error("body", "a body model .npz path", "\"\""));
        }
        if self.body_faces != 0 {
            check.range("body_faces", self.body_faces, 100, 10_000_000)?;
        }
        check_colour(check, "skin", self.skin)?;
        check_colour(check, "underwear", self.underwear)?;
        check.range("texture_size", self.texture_size, 8, 4096)?;
        if let Some(i) = self.betas.iter().position(|b| !b.is_finite()) {
            return Err(check.error(
                "betas",
                "a list of finite shape coefficients, e.g. [0.0, 1.0]",
                format!("{} at index {i}", self.betas[i]),
            ));
        }
        Ok(())
    }
}

impl Validate for MotionConfig {
    fn validate(&self, check: &mut Checker) -> Result<(), ConfigError> {
        for (key, name) in [("train", &self.train), ("heldout", &self.heldout)] {
            if let Err(e) = MotionSource::parse(name) {
                return Err(check.error(
                    key,
                    format!("{e}, or a motion file ending in .npz"),
                    format!("`{name}`"),
                ));
            }
        }
        check.range("train_frames", self.train_frames, 3, 100_000)?;
        check.range("heldout_frames", self.heldout_frames, 3, 100_000)?;
        check.positive("fps", self.fps)?;
        check.range("amplitude", self.amplitude, 1e-6, MAX_AMPLITUDE)?;
        check.range("speed", self.speed, 1e-6, MAX_SPEED)?;
        check.range("ease_frames", self.ease_frames, 1, 100_000)
    }
}

impl Validate for ClothConfig {
    fn validate(&self, check: &mut Checker) -> Result<(), ConfigError> {
        check.range("pin_top", self.pin_top, 0.0, 1.0)?;
        check.range("settle_frames", self.settle_frames, 0, 10_000)?;
        for (key, v) in [
            ("density", self.material.density),
            ("lame_mu", self.material.lame_mu),
            ("lame_lambda", self.material.lame_lambda),
            ("bending", self.material.bending),
        ] {
            check.positive(&format!("material.{key}"), v as f64)?;
        }
        check.nested("solver", &self.solver)
    }
}

impl Validate for CameraRigConfig {
    fn validate(&self, check: &mut Checker) -> Result<(), ConfigError> {
        check.range("count", self.count, 1, 10_000)?;
        check.range("width", self.width, 8, 16_384)?;
        check.range("height", self.height, 8, 16_384)?;
        check.range("focal", self.focal, 0.1, 20.0)?;
        if self.elevations_deg.is_empty() || self.elevations_deg.len() > self.count {
            return Err(check.error(
                "elevations_deg",
                format!(
                    "1 to {} ring elevations (at most one ring per camera)",
                    self.count
                ),
                format!("{} rings", self.elevations_deg.len()),
            ));
        }
        for (i, e) in self.elevations_deg.iter().enumerate() {
            check.range(&format!("elevations_deg[{i}]"), *e, -80.0, 80.0)?;
        }
        check.range("distance", self.distance, 0.0, 1e4)?;
        check.range("margin", self.margin, 1.0, 10.0)
    }
}

impl Validate for RenderConfig {
    fn validate(&self, check: &mut Checker) -> Result<(), ConfigError> {
        check.range("supersample", self.supersample, 1, 8)?;
        if !matches!(self.format.as_str(), "png" | "jpg" | "jpeg") {
            return Err(check.error("format", "`png` or `jpg`", format!("`{}`", self.format)));
        }
        Ok(())
    }
}

impl Validate for NoiseConfig {
    fn validate(&self, check: &mut Checker) -> Result<(), ConfigError> {
        check.range("pose_std", self.pose_std, 0.0, 0.5)?;
        check.range("transl_std", self.transl_std, 0.0, 0.5)
    }
}

impl Validate for SynthConfig {
    fn validate(&self, check: &mut Checker) -> Result<(), ConfigError> {
        check.nested("runtime", &self.runtime)?;
        check.nested("subject", &self.subject)?;
        check.nested("garment", &self.garment)?;
        check.nested("motion", &self.motion)?;
        check.nested("cloth", &self.cloth)?;
        check.nested("cameras", &self.cameras)?;
        check.nested("render", &self.render)?;
        check.range(
            "heldout.cameras",
            self.heldout.cameras,
            1,
            self.cameras.count,
        )?;
        check.nested("noise", &self.noise)
    }
}

impl SynthConfig {
    /// Reads `path` (or the embedded demo config for `None`) with `--set` overrides.
    pub fn load(path: Option<&Path>, overrides: &[String]) -> Result<Self, ConfigError> {
        match path {
            Some(p) => crate::config::load_config(p, overrides),
            None => crate::config::parse_config(
                Path::new("<embedded configs/synth-demo.toml>"),
                DEMO_CONFIG,
                overrides,
            ),
        }
    }
}
