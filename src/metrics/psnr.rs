//! Peak signal-to-noise ratio for images in [0, 1] (peak value 1).

use super::check_pair;
use crate::{Error, Result};
use burn::tensor::Tensor;

/// `PSNR = 10·log10(1 / MSE)` in dB for a host MSE value (images in [0, 1]).
pub fn psnr_from_mse(mse: f64) -> f64 {
    -10.0 * mse.log10()
}

/// `−10·log10(MSE)` as a tensor, with `MSE` floored at 1e-20 so identical images give a large
/// finite value (200 dB) instead of +∞.
fn psnr_of_mse(mse: Tensor<1>) -> Tensor<1> {
    mse.clamp_min(1e-20)
        .log()
        .mul_scalar(-10.0 / std::f64::consts::LN_10)
}

/// Full-image PSNR: `10·log10(1 / mean((pred − target)²))` over all pixels and channels
/// (3DGS `utils/image_utils.py::psnr`). Differentiable in both images.
pub fn psnr(pred: Tensor<3>, target: Tensor<3>) -> Result<Tensor<1>> {
    check_pair("psnr", &pred, &target)?;
    Ok(psnr_of_mse((pred - target).powi_scalar(2).mean()))
}

/// Masked PSNR, the ActorsHQ official protocol (`actorshq/evaluation/evaluate.py`): the MSE is
/// taken over the pixels with `mask > 0` only, all channels,
/// `MSE = Σ_{p: m_p>0} Σ_c (pred − target)² / (C · #{p: m_p > 0})`, images in [0, 1].
/// (Cropping to the mask's bounding box first, as ActorsHQ does, does not change this value.)
/// An empty mask is an error.
pub fn psnr_masked(pred: Tensor<3>, target: Tensor<3>, mask: Tensor<2>) -> Result<Tensor<1>> {
    let [h, w, c] = check_pair("psnr_masked", &pred, &target)?;
    if mask.dims() != [h, w] {
        return Err(Error::invalid(
            "psnr_masked mask",
            format!("expected shape [{h}, {w}], got {:?}", mask.dims()),
        ));
    }
    let inside = mask.greater_elem(0.0).float();
    let count: f32 = inside.clone().sum().into_scalar();
    if count < 0.5 {
        return Err(Error::invalid("psnr_masked mask", "no pixel has mask > 0"));
    }
    let sq = (pred - target)
        .powi_scalar(2)
        .sum_dim(2)
        .squeeze_dim::<2>(2);
    let mse = (sq * inside).sum().div_scalar(count as f64 * c as f64);
    Ok(psnr_of_mse(mse))
}
