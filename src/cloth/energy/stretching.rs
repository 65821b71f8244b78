//! StVK membrane stretching (HOOD `stretching_energy.py`; research note §4.1).

use super::{dot_rows, rows};
use crate::cloth::garment::GarmentTensors;
use burn::tensor::Tensor;

/// Per-face deformation-gradient columns `F = Ds · Dm⁻¹` (3×2, returned as its two columns `[F, 3]`),
/// with `Ds = [x0 − x2, x1 − x2]` of the current positions `x` (`[V, 3]`).
pub fn deformation_gradient(garment: &GarmentTensors, x: &Tensor<2>) -> [Tensor<2>; 2] {
    let [i0, i1, i2] = &garment.face_corners;
    let x2 = rows(x, i2);
    let d0 = rows(x, i0) - x2.clone();
    let d1 = rows(x, i1) - x2;
    let nf = garment.dm_inv.dims()[0];
    let m = |k: usize| garment.dm_inv.clone().slice([0..nf, k..k + 1]);
    // Column j of Ds·Dm⁻¹ is d0·Dm⁻¹[0][j] + d1·Dm⁻¹[1][j].
    let f0 = d0.clone() * m(0) + d1.clone() * m(2);
    let f1 = d0 * m(1) + d1 * m(3);
    [f0, f1]
}

/// StVK membrane energy
/// `E = Σ_faces A_rest · h · ψ`, `ψ = μ G:G + ½ λ tr(G)²`, `G = ½(FᵀF − I)`, `F = Ds·Dm⁻¹`
/// (HOOD writes ψ as `tr(SᵀG)` with `S = μG + ½λ tr(G) I`, which is the same). Returns `[1]`.
/// `lame_mu`, `lame_lambda` are `[1]` tensors so autodiff reaches the material.
pub fn stretching_energy(
    garment: &GarmentTensors,
    x: &Tensor<2>,
    lame_mu: &Tensor<1>,
    lame_lambda: &Tensor<1>,
    thickness: f64,
) -> Tensor<1> {
    let [f0, f1] = deformation_gradient(garment, x);
    let g00 = (dot_rows(&f0, &f0) - 1.0) * 0.5;
    let g11 = (dot_rows(&f1, &f1) - 1.0) * 0.5;
    let g01 = dot_rows(&f0, &f1) * 0.5;
    let g_contract = g00.clone().square() + g11.clone().square() + g01.square() * 2.0;
    let trace_sq = (g00 + g11).square();
    let weight = garment.face_area.clone() * thickness;
    let shear = (weight.clone() * g_contract).sum();
    let bulk = (weight * trace_sq).sum();
    lame_mu.clone() * shear + lame_lambda.clone() * bulk * 0.5
}
