//! Image quality metrics and perceptual losses: PSNR, SSIM and LPIPS (PICA §3.3 training losses,
//! §4 evaluation).
//!
//! Images are Burn tensors `[H, W, C]` with values in [0, 1] (C = 3 for LPIPS), masks `[H, W]`. The
//! tensor functions ([`psnr`], [`psnr_masked`], [`ssim`], [`Lpips::forward`]) are ordinary Burn
//! tensor code: they backpropagate on an autodiff device (training losses `1 − ssim`, LPIPS) and run
//! unchanged on a plain device (evaluation). [`ssim_skimage`] and the [`actorshq`] protocol are
//! evaluation-only host code on 8-bit arrays.
//!
//! Two SSIM protocols exist and give different numbers on the same images:
//! - 3DGS (`gaussian-splatting/utils/loss_utils.py::ssim`): 11-tap Gaussian σ = 1.5, zero padding,
//!   population variances, mean over the whole map — [`ssim`];
//! - scikit-image `structural_similarity` defaults (ActorsHQ's official evaluation): 7×7 uniform
//!   window, sample covariance, data range 255, (win − 1)/2 border cropped — [`ssim_skimage`].

pub mod actorshq;
pub mod lpips;
mod psnr;
mod ssim;
mod ssim_skimage;

pub use actorshq::{ActorsHqScores, MaskBox, actorshq_scores, mask_bbox, quantize_u8};
pub use lpips::{Lpips, LpipsNet};
pub use psnr::{psnr, psnr_from_mse, psnr_masked};
pub use ssim::{SSIM_C1, SSIM_C2, SSIM_SIGMA, SSIM_WINDOW, gaussian_window, ssim};
pub use ssim_skimage::{SKIMAGE_WINDOW, ssim_skimage};

use crate::{Error, Result};
use burn::tensor::Tensor;

/// Checks that `pred` and `target` are images of one shape `[H, W, C]` with `H, W, C ≥ 1`.
pub(crate) fn check_pair(what: &str, pred: &Tensor<3>, target: &Tensor<3>) -> Result<[usize; 3]> {
    let dims = pred.dims();
    if dims != target.dims() {
        return Err(Error::invalid(
            what,
            format!(
                "pred and target must have one shape [H, W, C]; got {:?} and {:?}",
                dims,
                target.dims()
            ),
        ));
    }
    if dims.contains(&0) {
        return Err(Error::invalid(
            what,
            format!("empty image of shape {dims:?}"),
        ));
    }
    Ok(dims)
}

/// Copies a `[H, W, C]` tensor to a host array (f32).
pub(crate) fn to_host3(t: Tensor<3>) -> Result<ndarray::Array3<f32>> {
    let [h, w, c] = t.dims();
    let data = t
        .into_data()
        .convert::<f32>()
        .try_into_vec::<f32>()
        .map_err(|e| Error::invalid("image tensor", format!("not readable as f32: {e:?}")))?;
    ndarray::Array3::from_shape_vec((h, w, c), data)
        .map_err(|e| Error::invalid("image tensor", e.to_string()))
}

/// Copies a `[H, W]` tensor to a host array (f32).
pub(crate) fn to_host2(t: Tensor<2>) -> Result<ndarray::Array2<f32>> {
    let [h, w] = t.dims();
    let data = t
        .into_data()
        .convert::<f32>()
        .try_into_vec::<f32>()
        .map_err(|e| Error::invalid("mask tensor", format!("not readable as f32: {e:?}")))?;
    ndarray::Array2::from_shape_vec((h, w), data)
        .map_err(|e| Error::invalid("mask tensor", e.to_string()))
}
