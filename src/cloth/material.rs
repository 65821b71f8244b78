//! [`Material`]: PICA's garment parameters ρ ∈ R⁴ (HOOD's material; research note §4.7).

use crate::{Error, Result};
use serde::{Deserialize, Serialize};

/// Membrane thickness h used by the StVK energy (HOOD / SNUG), metres.
pub const THICKNESS: f32 = 4.7e-4;

/// Garment material ρ = (area density, Lamé μ, Lamé λ, bending stiffness).
///
/// In files, a key left out takes HOOD's default ([`Material::default`]), so a config or
/// `--set cloth.material.bending=…` can change one parameter alone.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Material {
    /// Area density, kg/m².
    pub density: f32,
    /// Lamé μ, Pa.
    pub lame_mu: f32,
    /// Lamé λ, Pa.
    pub lame_lambda: f32,
    /// Bending stiffness k, N·m.
    pub bending: f32,
}

impl Default for Material {
    /// HOOD's inference defaults (SNUG/ARCSim values: E = 0.7e5 Pa, ν = 0.485, 426 kg/m³).
    fn default() -> Self {
        Self {
            density: 0.20022,
            lame_mu: 23600.0,
            lame_lambda: 44400.0,
            bending: 3.962_578e-5,
        }
    }
}

/// HOOD's training ranges (inclusive) for each parameter, in the order of [`Material::to_array`].
pub const MATERIAL_RANGES: [(f32, f32); 4] = [
    (0.0434, 0.7),
    (15_909.0, 63_636.0),
    (3_535.414_4, 93_333.734),
    (6.370_782e-8, 1.313_974e-3),
];

impl Material {
    /// ρ as `[density, μ, λ, k]`.
    pub fn to_array(&self) -> [f32; 4] {
        [self.density, self.lame_mu, self.lame_lambda, self.bending]
    }

    /// From `[density, μ, λ, k]`, validated.
    pub fn from_array(a: [f32; 4]) -> Result<Self> {
        let m = Self {
            density: a[0],
            lame_mu: a[1],
            lame_lambda: a[2],
            bending: a[3],
        };
        m.validate()?;
        Ok(m)
    }

    /// Every parameter finite and positive (the solver needs μ, λ > 0 for a convex membrane).
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [
            ("density", self.density),
            ("lame_mu", self.lame_mu),
            ("lame_lambda", self.lame_lambda),
            ("bending", self.bending),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::invalid(
                    format!("material {name}"),
                    format!("a finite value > 0, got {v}"),
                ));
            }
        }
        Ok(())
    }

    /// Whether every parameter lies in HOOD's training range (outside it the GNN extrapolates).
    pub fn in_training_range(&self) -> bool {
        self.to_array()
            .iter()
            .zip(MATERIAL_RANGES)
            .all(|(v, (lo, hi))| *v >= lo && *v <= hi)
    }
}
