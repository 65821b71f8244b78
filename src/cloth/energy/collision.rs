//! Cubic body-collision penalty (HOOD `collision_penalty.py`; research note §4.5).

use super::contact::ContactTensors;
use burn::tensor::Tensor;

/// Collision penalty settings.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CollisionParams {
    /// Margin ε, m: vertices closer than ε to the body (along the normal) are penalised.
    pub eps: f64,
    /// Weight w (J/m³).
    pub weight: f64,
}

impl Default for CollisionParams {
    /// ε = 2 mm and HOOD's final ramped weight 5·10⁵ (training starts at 5·10³).
    fn default() -> Self {
        Self {
            eps: 2e-3,
            weight: 5e5,
        }
    }
}

impl CollisionParams {
    /// The variant HOOD's metrics use (`criterions/aux/collision_metrics.py`): ε = 1 mm, weight 1.
    pub fn hood_metric() -> Self {
        Self {
            eps: 1e-3,
            weight: 1.0,
        }
    }
}

/// `E = w Σ_i max(ε − d_i, 0)³`, `d_i = (x_i(t+1) − c_i(t+1))·n_i(t+1)`: the signed distance along
/// the unit normal of the paired body face at `y_next`, to the paired closest point (face and
/// barycentrics held fixed from the start of the step). Zero for `d ≥ ε`. Returns `[1]`.
pub fn collision_energy(
    contact: &ContactTensors,
    x_next: &Tensor<2>,
    y_next: &Tensor<2>,
    params: CollisionParams,
) -> Tensor<1> {
    let d = contact.signed_distances(x_next, y_next);
    let pen = (d.neg() + params.eps).clamp_min(0.0);
    (pen.clone().square() * pen).sum() * params.weight
}
