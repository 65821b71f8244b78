//! `[solver]`: the implicit cloth solver's settings (TOML, validated on load).

use super::stvk::Projection;
use crate::config::{Checker, ConfigError, Validate};
use serde::{Deserialize, Serialize};

/// Settings of [`super::ClothSimulator`]. Defaults follow HOOD where HOOD has a value.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SolverConfig {
    /// Frames per second of the output sequence (HOOD: 30).
    pub fps: f64,
    /// Implicit steps per frame to start with.
    pub substeps: usize,
    /// A frame whose steps do not converge is redone with twice the substeps, up to this many.
    pub max_substeps: usize,
    /// Newton stops when the mean per-vertex gradient norm ‖∂E/∂xᵢ‖ is at most this, N.
    pub tolerance: f64,
    pub max_newton_iterations: usize,
    /// Floor of the relative residual of each conjugate-gradient solve (the forcing term is
    /// `√(‖g‖/‖g₀‖)` capped at 0.1 above it).
    pub cg_tolerance: f64,
    pub cg_max_iterations: usize,
    /// Gravitational acceleration along −y, m/s².
    pub gravity: f64,
    /// Collision penalty weight w in `w max(ε − d, 0)³` (HOOD ramps 5e3 → 5e5), J/m³.
    pub collision_weight: f64,
    /// Collision margin ε, m (HOOD: 2e-3).
    pub collision_margin: f64,
    /// Cloth vertices farther than this from the body get no contact in a step, m.
    pub contact_radius: f64,
    /// Also keep body vertices on their side of the cloth faces (the body-vertex → cloth-face
    /// penalty, [`super::contact::FaceContact`]), not only cloth vertices outside the body.
    pub body_vertex_contacts: bool,
    /// Friction coefficient μ (HOOD: 0.5); 0 disables friction.
    pub friction: f64,
    /// Slip per step below which friction is static (IPC's ε_v Δt), m.
    pub friction_slip: f64,
    /// How StVK Hessians are made PSD: "stress-clamp" (default) or "eigen".
    pub projection: Projection,
    /// Bending rest angle zero (HOOD) instead of the rest mesh's dihedral angles.
    pub flat_rest_bending: bool,
    /// Which body point each cloth vertex's collision term pairs it with in a step:
    /// "end" (HOOD) or "carried" ([`ContactPairing`]).
    pub contact_pairing: ContactPairing,
}

/// How a cloth vertex is paired with the body for one step's collision term
/// ([`super::contact`]); `x₀` is the vertex at the step's start.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ContactPairing {
    /// HOOD's: the closest point to `x₀` on the body at the step's *end*, with that face's
    /// normal. When a limb moves farther than the cloth's distance to it within one step (a
    /// thigh sweeping through a hem in a fast squat), `x₀` can end up inside the limb and
    /// closest to its far side, so the term pushes the vertex through the limb.
    #[default]
    End,
    /// The closest point to `x₀` on the body at the step's *start* — face `f`, barycentrics
    /// `b` — carried to the step's end, `p = Σₖ bₖ y_end[fₖ]`, with `f`'s normal at the end:
    /// the vertex keeps the surface point it was beside when the step began, so a limb that
    /// sweeps through it pushes it along on the side it started on. A vertex with no start
    /// point within `contact_radius` (a limb arriving from farther away) falls back to `End`.
    Carried,
}

impl Default for SolverConfig {
    fn default() -> Self {
        Self {
            fps: 30.0,
            substeps: 1,
            max_substeps: 8,
            tolerance: 1e-6,
            max_newton_iterations: 60,
            cg_tolerance: 1e-4,
            cg_max_iterations: 2000,
            gravity: 9.81,
            collision_weight: 5e5,
            collision_margin: 2e-3,
            contact_radius: 0.05,
            body_vertex_contacts: true,
            friction: 0.5,
            friction_slip: 1e-4,
            projection: Projection::StressClamp,
            flat_rest_bending: false,
            contact_pairing: ContactPairing::End,
        }
    }
}

impl Validate for SolverConfig {
    fn validate(&self, check: &mut Checker) -> Result<(), ConfigError> {
        check.positive("fps", self.fps)?;
        check.range("substeps", self.substeps, 1, 1024)?;
        check.range("max_substeps", self.max_substeps, self.substeps, 4096)?;
        check.positive("tolerance", self.tolerance)?;
        check.range(
            "max_newton_iterations",
            self.max_newton_iterations,
            1,
            100_000,
        )?;
        check.range("cg_tolerance", self.cg_tolerance, 1e-14, 0.5)?;
        check.range("cg_max_iterations", self.cg_max_iterations, 1, 1_000_000)?;
        check.range("gravity", self.gravity, 0.0, 1e3)?;
        check.range("collision_weight", self.collision_weight, 0.0, 1e15)?;
        check.positive("collision_margin", self.collision_margin)?;
        check.positive("contact_radius", self.contact_radius)?;
        check.range("friction", self.friction, 0.0, 10.0)?;
        check.positive("friction_slip", self.friction_slip)?;
        Ok(())
    }
}

impl SolverConfig {
    /// Validates an in-memory config (errors name the key as in a TOML `[solver]` table).
    pub fn check(&self) -> crate::Result<()> {
        let mut c = Checker::new("<solver config>");
        c.nested("solver", self)?;
        Ok(())
    }
}

/// A `pica cloth simulate` config file: `[runtime]`, `[solver]` and `[material]` tables.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct ClothSimConfig {
    /// Threads (the solver runs native f64 code on rayon, not Burn tensors) and seed.
    pub runtime: crate::config::RuntimeConfig,
    pub solver: SolverConfig,
    /// The garment material ρ (density, lame_mu, lame_lambda, bending; a key left out is
    /// HOOD's default).
    pub material: crate::cloth::Material,
}

impl Validate for ClothSimConfig {
    fn validate(&self, check: &mut Checker) -> Result<(), ConfigError> {
        check.nested("runtime", &self.runtime)?;
        check.nested("solver", &self.solver)?;
        for (key, v) in [
            ("density", self.material.density),
            ("lame_mu", self.material.lame_mu),
            ("lame_lambda", self.material.lame_lambda),
            ("bending", self.material.bending),
        ] {
            check.positive(&format!("material.{key}"), v as f64)?;
        }
        Ok(())
    }
}

/// A config of the `[solver]` table alone: what `--set solver.KEY=VALUE` overrides where a
/// command's solver settings come from elsewhere (`pica animate`, `pica eval --cloth`, `pica
/// cloth fit` on a capture's `synth.json`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SolverTable {
    pub solver: SolverConfig,
}

impl Validate for SolverTable {
    fn validate(&self, check: &mut Checker) -> Result<(), ConfigError> {
        check.nested("solver", &self.solver)
    }
}

impl SolverTable {
    /// `solver` with the `solver.*` entries of `overrides` applied (others are ignored);
    /// `source` names where `solver` came from in errors.
    pub fn overridden(
        solver: SolverConfig,
        overrides: &[String],
        source: &std::path::Path,
    ) -> Result<SolverConfig, ConfigError> {
        let own: Vec<String> = overrides
            .iter()
            .filter(|o| o.trim_start().starts_with("solver."))
            .cloned()
            .collect();
        if own.is_empty() {
            return Ok(solver);
        }
        let text = toml::to_string(&SolverTable { solver }).map_err(|e| ConfigError::Parse {
            path: source.to_path_buf(),
            message: e.to_string(),
        })?;
        let table: SolverTable = crate::config::parse_config(source, &text, &own)?;
        Ok(table.solver)
    }
}
