//! The ActorsHQ official evaluation protocol (`actorshq/evaluation/evaluate.py`, Işık et al.
//! 2023): both images are cropped to the bounding box of the foreground mask
//! (`cv2.boundingRect(mask)`), then
//! - PSNR is masked: the MSE over the mask > 0 pixels only, images in [0, 1] ([`psnr_masked`]);
//! - SSIM is scikit-image's `structural_similarity(gt_u8, pred_u8, channel_axis=2)` with its
//!   defaults on the 8-bit crops ([`ssim_skimage`]);
//! - LPIPS is AlexNet-LPIPS v0.1 with `normalize=True` on the crops ([`Lpips`]).
//!
//! Choices where the protocol leaves room: the float→8-bit conversion is `round(clamp(x, 0, 1)·255)`
//! ([`quantize_u8`]), and LPIPS sees the float crops (not re-quantised).

use super::{Lpips, psnr_masked, ssim_skimage, to_host2, to_host3};
use crate::{Error, Result};
use burn::tensor::Tensor;
use ndarray::{Array3, ArrayView2, ArrayView3};

/// A half-open pixel box `[y0, y1) × [x0, x1)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MaskBox {
    pub y0: usize,
    pub y1: usize,
    pub x0: usize,
    pub x1: usize,
}

/// The bounding box of the pixels with `mask > 0` (as `cv2.boundingRect` on a binary mask),
/// `None` for an empty mask.
pub fn mask_bbox(mask: ArrayView2<f32>) -> Option<MaskBox> {
    let mut bbox: Option<MaskBox> = None;
    for ((y, x), &m) in mask.indexed_iter() {
        if m > 0.0 {
            let b = bbox.get_or_insert(MaskBox {
                y0: y,
                y1: y + 1,
                x0: x,
                x1: x + 1,
            });
            b.y0 = b.y0.min(y);
            b.y1 = b.y1.max(y + 1);
            b.x0 = b.x0.min(x);
            b.x1 = b.x1.max(x + 1);
        }
    }
    bbox
}

/// `round(clamp(x, 0, 1) · 255)` as 8-bit values (NaN maps to 0).
pub fn quantize_u8(img: ArrayView3<f32>) -> Array3<u8> {
    img.mapv(|v| (v.clamp(0.0, 1.0) * 255.0).round() as u8)
}

/// The three ActorsHQ scores of one view.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActorsHqScores {
    /// Masked PSNR, dB.
    pub psnr: f64,
    /// scikit-image-default SSIM of the 8-bit mask-box crops.
    pub ssim: f64,
    /// AlexNet-LPIPS of the crops, when a network was given.
    pub lpips: Option<f64>,
}

/// Scores `pred` against `target` (`[H, W, 3]` in [0, 1]) under the ActorsHQ protocol with the
/// foreground `mask [H, W]` (> 0 = foreground). `lpips` should be the AlexNet network for the
/// official numbers. Errors on an empty mask or a crop too small for SSIM (7 px) or LPIPS.
pub fn actorshq_scores(
    pred: Tensor<3>,
    target: Tensor<3>,
    mask: Tensor<2>,
    lpips: Option<&Lpips>,
) -> Result<ActorsHqScores> {
    let psnr: f32 = psnr_masked(pred.clone(), target.clone(), mask.clone())?.into_scalar();
    let mask_host = to_host2(mask)?;
    let b = mask_bbox(mask_host.view())
        .ok_or_else(|| Error::invalid("actorshq mask", "no pixel has mask > 0"))?;
    let crop = |t: Tensor<3>| t.slice([b.y0..b.y1, b.x0..b.x1, 0..3]);
    let (pred_crop, target_crop) = (crop(pred), crop(target));
    let pred_u8 = quantize_u8(to_host3(pred_crop.clone())?.view());
    let target_u8 = quantize_u8(to_host3(target_crop.clone())?.view());
    let ssim = ssim_skimage(pred_u8.view(), target_u8.view())?;
    let lpips = match lpips {
        Some(net) => {
            let d: f32 = net.forward(pred_crop, target_crop)?.into_scalar();
            Some(d as f64)
        }
        None => None,
    };
    Ok(ActorsHqScores {
        psnr: psnr as f64,
        ssim,
        lpips,
    })
}
