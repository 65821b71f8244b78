//! Body-cloth friction (HOOD `friction_energy.py`; research note §4.6).
//!
//! pica's decisions on HOOD's quirks, deliberately:
//! * **Distance mask**: HOOD compares pytorch3d's *squared* distances with the radius (so 3 mm
//!   acts as ≈ 5.5 cm). pica compares the true distance to the closest body point with the radius
//!   (3 mm), as the parameter's name says.
//! * **Mask frames**: HOOD requires the radius at both the previous and the predicted frame, which
//!   makes the energy jump as `x(t+1)` moves. pica evaluates the mask once, at the start of the
//!   step (`x(t)` vs `y(t)`), and holds it fixed with the correspondence: the energy is smooth in
//!   `x(t+1)`, which a Newton solver needs.
//! * **Floor factor**: HOOD multiplies by `sqrt(1 − cos²(δ_t, ẑ) + 10⁻⁴)` with a fixed z "floor"
//!   normal although y is up. pica drops it (factor 1): friction does not depend on the world axes.
//! * **Frame offsets**: HOOD's training pairs body frames (t−1, t) with cloth frames (t, t+1).
//!   pica uses (t, t+1) for both, which is also what HOOD's metrics do.
//! * **Normal**: HOOD uses the unnormalised mean of the two face normals; pica normalises the mean.
//! * **Kink at zero slip**: `|δ_t|` is replaced by `sqrt(|δ_t|² + η²) − η` with
//!   η = [`FrictionParams::smoothing`] (10⁻⁶ m/frame by default), so the gradient exists everywhere;
//!   the energy differs from HOOD's by less than μ m g η per vertex.

use super::contact::ContactTensors;
use super::dot_rows;
use crate::cloth::garment::GarmentTensors;
use burn::tensor::Tensor;

/// Friction settings.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FrictionParams {
    /// Coefficient μ (HOOD 0.5).
    pub mu: f64,
    /// Vertices within this distance of the body at the start of the step get friction, m.
    pub radius: f64,
    /// Smoothing length η of the slip norm, m/frame.
    pub smoothing: f64,
}

impl Default for FrictionParams {
    fn default() -> Self {
        Self {
            mu: 0.5,
            radius: 3e-3,
            smoothing: 1e-6,
        }
    }
}

/// `E = Σ_i μ m_i g · mask_i · ‖δ_t,i‖_η` with body slip `Δc = c(y(t+1)) − c(y(t))` of the paired
/// point, cloth slip `δ = x(t+1) − (x(t) + Δc)`, `n = normalize(n(y(t)) + n(y(t+1)))`,
/// `δ_t = δ − (δ·n) n` and `‖v‖_η = sqrt(|v|² + η²) − η`. Returns `[1]`.
#[allow(clippy::too_many_arguments)]
pub fn friction_energy(
    garment: &GarmentTensors,
    contact: &ContactTensors,
    x_next: &Tensor<2>,
    x_t: &Tensor<2>,
    y_t: &Tensor<2>,
    y_next: &Tensor<2>,
    density: &Tensor<1>,
    gravity: f64,
    params: FrictionParams,
) -> Tensor<1> {
    let body_slip = contact.points(y_next) - contact.points(y_t);
    let delta = x_next.clone() - x_t.clone() - body_slip;
    let n_sum = contact.normals(y_t) + contact.normals(y_next);
    let n = super::unit_rows(n_sum);
    let tangential = delta.clone() - n.clone() * dot_rows(&delta, &n);
    let eta = params.smoothing;
    let slip = (dot_rows(&tangential, &tangential) + eta * eta).sqrt() - eta;
    let weighted = (garment.vertex_area.clone() * contact.friction_mask.clone() * slip).sum();
    density.clone() * weighted * (params.mu * gravity)
}
