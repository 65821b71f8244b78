//! Inertia and gravity (HOOD `inertia.py`, `gravitational_energy.py`; research note §4.3–4.4).

use crate::cloth::garment::GarmentTensors;
use burn::tensor::Tensor;

/// Inertia `E = Σ_i m_i |x_i(t+1) − (x_i(t) + v_i(t))|² / (2 dt²)` with `m_i = density · A_i`
/// (lumped rest area) and `v(t)` the per-frame velocity `x(t) − x(t−1)` (m/frame). Zero at the
/// ballistic prediction `x(t+1) = x(t) + v(t)`. Returns `[1]`.
pub fn inertia_energy(
    garment: &GarmentTensors,
    x_next: &Tensor<2>,
    x_t: &Tensor<2>,
    v_t: &Tensor<2>,
    density: &Tensor<1>,
    dt: f64,
) -> Tensor<1> {
    let d = x_next.clone() - x_t.clone() - v_t.clone();
    let weighted = (garment.vertex_area.clone() * d.square()).sum();
    density.clone() * weighted / (2.0 * dt * dt)
}

/// Gravity `E = Σ_i m_i · g · y_i(t+1)` (y up; absolute height, as HOOD). Returns `[1]`.
pub fn gravity_energy(
    garment: &GarmentTensors,
    x_next: &Tensor<2>,
    density: &Tensor<1>,
    gravity: f64,
) -> Tensor<1> {
    let n = x_next.dims()[0];
    let y = x_next.clone().slice([0..n, 1..2]);
    density.clone() * (garment.vertex_area.clone() * y).sum() * gravity
}
