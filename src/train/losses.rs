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

#[cfg(test)]
mod tests {
    #![allow(deprecated)]
    use super::*;
    use burn::tensor::{Device, TensorData};

    fn t2(v: &[f32], h: usize, w: usize) -> Tensor<2> {
        Tensor::from_data(TensorData::new(v.to_vec(), [h, w]), &Device::ndarray())
    }

    #[test]
    fn bce_matches_the_closed_form() {
        let p = [0.2f32, 0.9, 0.5, 0.7];
        let t = [0.0f32, 1.0, 1.0, 0.25];
        let expect: f64 = p
            .iter()
            .zip(&t)
            .map(|(&p, &t)| {
                -((t as f64) * (p as f64).ln() + (1.0 - t as f64) * (1.0 - p as f64).ln())
            })
            .sum::<f64>()
            / 4.0;
        let got = seg_bce(t2(&p, 2, 2), t2(&t, 2, 2)).into_scalar::<f32>() as f64;
        assert!((got - expect).abs() < 1e-6, "{got} vs {expect}");
    }

    #[test]
    fn opacity_sparsity_is_lowest_at_the_bounds() {
        let d = Device::ndarray();
        let at = |o: f32| {
            opacity_sparsity(Tensor::from_data(TensorData::new(vec![o; 3], [3]), &d))
                .into_scalar::<f32>()
        };
        assert!((at(0.5) - 2.0 * 0.5f32.ln()).abs() < 1e-6);
        assert!(at(0.99) < at(0.9) && at(0.9) < at(0.5));
        assert!(at(0.01) < at(0.1) && at(0.1) < at(0.5));
        assert!(at(0.0).is_finite() && at(1.0).is_finite());
    }

    #[test]
    fn mse_and_psnr() {
        let a = t2(&[0.0, 0.5, 1.0, 0.25], 2, 2);
        let b = t2(&[0.1, 0.4, 0.9, 0.35], 2, 2);
        let m = mse(a, b).into_scalar::<f32>() as f64;
        assert!((m - 0.01).abs() < 1e-7);
        assert!((psnr_from_mse(m) - 20.0).abs() < 1e-4);
    }
}
