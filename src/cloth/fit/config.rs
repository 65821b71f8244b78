//! `configs/fit.toml`: `[fit]` (which parameters, frames, the optimiser, the landscape),
//! `[solver]` (the one-step forward model when the sequence does not record its own) and
//! `[start]` (the material the fit starts from).

use crate::cloth::Material;
use crate::cloth::pins::PinRule;
use crate::cloth::solver::{MATERIAL_PARAMETERS, SolverConfig};
use crate::config::{Checker, ConfigError, Validate};
use serde::{Deserialize, Serialize};

/// One of the four material parameters ρ_j.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FitParameter {
    Density,
    LameMu,
    LameLambda,
    Bending,
}

impl FitParameter {
    pub const ALL: [FitParameter; 4] = [
        FitParameter::Density,
        FitParameter::LameMu,
        FitParameter::LameLambda,
        FitParameter::Bending,
    ];

    /// Index in `[density, μ, λ, k]`.
    pub fn index(self) -> usize {
        self as usize
    }

    pub fn name(self) -> &'static str {
        MATERIAL_PARAMETERS[self.index()]
    }

    /// Parses `density`, `lame_mu` (or `mu`), `lame_lambda` (or `lambda`), `bending` (or `k`).
    pub fn parse(text: &str) -> Option<Self> {
        Some(match text.trim() {
            "density" => Self::Density,
            "lame_mu" | "mu" => Self::LameMu,
            "lame_lambda" | "lambda" => Self::LameLambda,
            "bending" | "k" => Self::Bending,
            _ => return None,
        })
    }
}

/// `[fit]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FitSettings {
    /// The parameters fitted; the others stay at `[start]` (or `--density`).
    pub parameters: Vec<FitParameter>,
    /// First frame `t` whose step `t → t+1` is scored: at least 1 (the velocity needs
    /// `x(t−1)`), raised to 2 at more than one substep per frame (it needs `x(t−2)` too,
    /// [`super::teacher::teacher_velocity`]).
    pub first_frame: usize,
    /// Score every `frame_step`-th step.
    pub frame_step: usize,
    /// At most this many steps (spread evenly over the sequence); 0 = all.
    pub max_frames: usize,
    /// Levenberg–Marquardt iterations.
    pub iterations: usize,
    /// Initial LM damping λ (relative to the diagonal of JᵀJ).
    pub damping: f64,
    /// Stop when an accepted step lowers the loss by less than this fraction.
    pub tolerance: f64,
    /// Largest change of any log ρ_j in one step (a trust region in log space).
    pub max_log_step: f64,
    /// Points per axis of the loss landscape over log density × log bending (0: none).
    pub landscape_size: usize,
    /// Half-width of the landscape around the optimum, in decades of each parameter.
    pub landscape_decades: f64,
    /// Steps scored per landscape point (spread over the fitted ones); 0 = all of them.
    pub landscape_frames: usize,
    /// `--run`: the pinned waistband's width (the vertices within this of the canonical
    /// clothing's highest, or of its top boundary loop: `pin_rule`), m.
    pub pin_top: f64,
    /// `--run`: which vertices are pinned ([`PinRule`]: "height-band", "top-loop" or "waist").
    pub pin_rule: PinRule,
    /// `--run`: the simulator's rest shape ([`RestShape`]).
    pub rest: RestShape,
    /// `--run`: σ in frames of a Gaussian smoothing of the reconstructed motion in time before
    /// the fit ([`crate::cloth::fit::smooth_motion`]); 0 = none.
    pub smooth: f64,
}

/// The rest (stress-free) shape of a reconstructed garment's forward model (`pica cloth fit
/// --run`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RestShape {
    /// The avatar's trained canonical clothing mesh (PICA: the template the garment is cut
    /// as). A skinned reconstruction strains its edges against it wherever LBS stretches the
    /// garment (the fit's report gives the strain).
    #[default]
    Canonical,
    /// The reconstruction's first scored frame as it is (HOOD's "from any pose": the garment
    /// as it starts is stress-free), so only the motion after it strains the cloth.
    FirstFrame,
}

impl Default for FitSettings {
    fn default() -> Self {
        Self {
            parameters: FitParameter::ALL.to_vec(),
            first_frame: 1,
            frame_step: 1,
            max_frames: 48,
            iterations: 25,
            damping: 1e-3,
            tolerance: 1e-7,
            max_log_step: 1.0,
            landscape_size: 9,
            landscape_decades: 0.5,
            landscape_frames: 12,
            pin_top: 0.01,
            pin_rule: PinRule::HeightBand,
            rest: RestShape::Canonical,
            smooth: 0.0,
        }
    }
}

/// A `pica cloth fit` config file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct FitConfig {
    pub runtime: crate::config::RuntimeConfig,
    pub fit: FitSettings,
    /// The implicit solver of the one-step forward model. A synthetic capture's `synth.json`
    /// replaces it with the settings the capture was simulated with.
    pub solver: SolverConfig,
    /// The material the fit starts from (HOOD's default).
    pub start: Material,
}

impl Validate for FitSettings {
    fn validate(&self, check: &mut Checker) -> Result<(), ConfigError> {
        if self.parameters.is_empty() {
            return Err(check.error(
                "parameters",
                "at least one of density, lame_mu, lame_lambda, bending",
                "[]",
            ));
        }
        let mut seen = self.parameters.clone();
        seen.sort();
        seen.dedup();
        if seen.len() != self.parameters.len() {
            return Err(check.error(
                "parameters",
                "each parameter at most once",
                format!("{:?}", self.parameters),
            ));
        }
        check.range("first_frame", self.first_frame, 1, 1_000_000)?;
        check.range("frame_step", self.frame_step, 1, 1_000_000)?;
        check.range("iterations", self.iterations, 0, 10_000)?;
        check.range("damping", self.damping, 0.0, 1e6)?;
        check.range("tolerance", self.tolerance, 0.0, 1.0)?;
        check.positive("max_log_step", self.max_log_step)?;
        check.range("landscape_size", self.landscape_size, 0, 101)?;
        if self.landscape_size == 1 {
            return Err(check.error("landscape_size", "0 (none) or at least 2", 1));
        }
        check.positive("landscape_decades", self.landscape_decades)?;
        check.range("pin_top", self.pin_top, 0.0, 1.0)?;
        check.range("smooth", self.smooth, 0.0, 100.0)?;
        Ok(())
    }
}

impl Validate for FitConfig {
    fn validate(&self, check: &mut Checker) -> Result<(), ConfigError> {
        check.nested("runtime", &self.runtime)?;
        check.nested("fit", &self.fit)?;
        check.nested("solver", &self.solver)?;
        for (key, v) in [
            ("density", self.start.density),
            ("lame_mu", self.start.lame_mu),
            ("lame_lambda", self.start.lame_lambda),
            ("bending", self.start.bending),
        ] {
            check.positive(&format!("start.{key}"), v as f64)?;
        }
        Ok(())
    }
}
