//! Image-space training losses of PICA §3.3 (`L_mse`, `L_mask`, `L_seg`, `L_opac`) as Burn tensor
//! code, so they backpropagate through the splatter into the avatar. SSIM and LPIPS live in
//! [`crate::metrics`]; the geometry terms in [`crate::avatar`].

use burn::tensor::Tensor;

/// Clamp keeping logarithms finite in [`seg_bce`] and [`opacity_sparsity`].
pub const LOG_EPS: f32 = 1e-6;

/// `L_mse = mean((Î − I)²)` over pixels and channels.
pub fn mse<const D: usize>(pred: Tensor<D>, target: Tensor<D>) -> Tensor<1> {
    (pred - target).powi_scalar(2).mean()
}

/// `L_mask = mean((α̂ − M)²)`: L2 between the rendered alpha `[H,W]` and the foreground mask.
pub fn mask_l2(alpha: Tensor<2>, mask: Tensor<2>) -> Tensor<1> {
    mse(alpha, mask)
}

/// `L_seg = BCE(L̂, L) = −mean(L ln L̂ + (1 − L) ln(1 − L̂))` between the rendered clothing label
/// `L̂ = Σ_i α'_i Π_{j<i}(1 − α'_j) l_i` (`[H,W]`) and the clothing mask `L` (`[H,W]`, 0..1).
/// `L̂` is clamped to `[ε, 1 − ε]`, ε = [`LOG_EPS`].
pub fn seg_bce(label: Tensor<2>, cloth_mask: Tensor<2>) -> Tensor<1> {
    let p = label.clamp(LOG_EPS, 1.0 - LOG_EPS);
    let one_minus_p = p.clone().neg().add_scalar(1.0);
    let one_minus_t = cloth_mask.clone().neg().add_scalar(1.0);
    (cloth_mask * p.log() + one_minus_t * one_minus_p.log())
        .mean()
        .neg()
}

/// `L_opac = (1/N) Σ_i (ln o_i + ln(1 − o_i))` (Lombardi et al. 2019, PICA eq. opac): minimised
/// when every opacity is 0 or 1. Opacities are clamped to `[ε, 1 − ε]`; the value is ≤ 2 ln ½ … −∞
/// (negative by construction, its minimum is at the bounds).
pub fn opacity_sparsity(opacities: Tensor<1>) -> Tensor<1> {
    let o = opacities.clamp(LOG_EPS, 1.0 - LOG_EPS);
    let one_minus = o.clone().neg().add_scalar(1.0);
    (o.log() + one_minus.log()).mean()
}

/// PSNR of a mean squared error of images in [0, 1]: `−10 log10(mse)`.
pub fn psnr_from_mse(mse: f64) -> f64 {
    -10.0 * mse.max(1e-20).log10()
}
