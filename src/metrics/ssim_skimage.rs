//! SSIM with scikit-image's `structural_similarity` defaults on 8-bit colour images, the
//! protocol of ActorsHQ's official evaluation: `structural_similarity(a, b, channel_axis=-1,
//! data_range=255)` (scikit-image 0.19–0.25).
//!
//! Per channel, over each 7×7 window `w` (uniform weights, `N = 49`):
//! `μx = mean_w x`, `vx = N/(N−1)·(mean_w x² − μx²)` (sample covariance), likewise `vy`, `vxy`;
//! `S = ((2μxμy + C1)(2vxy + C2)) / ((μx² + μy² + C1)(vx + vy + C2))`, `C1 = (0.01·255)²`,
//! `C2 = (0.03·255)²`. The map is cropped by `(7 − 1)/2 = 3` pixels on every side before the
//! mean (so scikit-image's reflect padding never enters), and the channel means are averaged.
//! Window sums come from exact integer summed-area tables.

use crate::{Error, Result};
use ndarray::ArrayView3;

/// scikit-image's default window width.
pub const SKIMAGE_WINDOW: usize = 7;

/// scikit-image-default SSIM of two `[H, W, C]` 8-bit images (order does not matter).
/// Both sides must be at least 7 pixels, as scikit-image requires.
pub fn ssim_skimage(pred: ArrayView3<u8>, target: ArrayView3<u8>) -> Result<f64> {
    let (h, w, c) = pred.dim();
    if target.dim() != (h, w, c) {
        return Err(Error::invalid(
            "ssim_skimage",
            format!(
                "pred and target must have one shape [H, W, C]; got {:?} and {:?}",
                pred.dim(),
                target.dim()
            ),
        ));
    }
    if h < SKIMAGE_WINDOW || w < SKIMAGE_WINDOW || c == 0 {
        return Err(Error::invalid(
            "ssim_skimage",
            format!(
                "images must be at least {SKIMAGE_WINDOW}×{SKIMAGE_WINDOW} with ≥ 1 channel, got {h}×{w}×{c}"
            ),
        ));
    }
    let total: f64 = (0..c).map(|ch| channel_ssim(&pred, &target, ch)).sum();
    Ok(total / c as f64)
}

/// Mean SSIM of channel `ch` over the windows fully inside the image.
fn channel_ssim(x: &ArrayView3<u8>, y: &ArrayView3<u8>, ch: usize) -> f64 {
    let (h, w, _) = x.dim();
    // Summed-area tables of x, y, x², y², xy with a zero first row/column; every entry is an
    // integer below 2^53 for any image that fits in memory, so the window sums are exact.
    let stride = w + 1;
    let mut sat = vec![[0i64; 5]; (h + 1) * stride];
    for i in 0..h {
        let mut row = [0i64; 5];
        for j in 0..w {
            let a = x[[i, j, ch]] as i64;
            let b = y[[i, j, ch]] as i64;
            for (acc, v) in row.iter_mut().zip([a, b, a * a, b * b, a * b]) {
                *acc += v;
            }
            let above = sat[i * stride + j + 1];
            sat[(i + 1) * stride + j + 1] = std::array::from_fn(|k| above[k] + row[k]);
        }
    }
    let win = SKIMAGE_WINDOW;
    let n = (win * win) as f64;
    let cov_norm = n / (n - 1.0);
    let c1 = (0.01f64 * 255.0).powi(2);
    let c2 = (0.03f64 * 255.0).powi(2);
    let mut sum = 0.0;
    let mut count = 0usize;
    for i0 in 0..=h - win {
        for j0 in 0..=w - win {
            let (i1, j1) = (i0 + win, j0 + win);
            let s: [f64; 5] = std::array::from_fn(|k| {
                (sat[i1 * stride + j1][k] - sat[i0 * stride + j1][k] - sat[i1 * stride + j0][k]
                    + sat[i0 * stride + j0][k]) as f64
                    / n
            });
            let (ux, uy) = (s[0], s[1]);
            let vx = cov_norm * (s[2] - ux * ux);
            let vy = cov_norm * (s[3] - uy * uy);
            let vxy = cov_norm * (s[4] - ux * uy);
            sum += ((2.0 * ux * uy + c1) * (2.0 * vxy + c2))
                / ((ux * ux + uy * uy + c1) * (vx + vy + c2));
            count += 1;
        }
    }
    sum / count as f64
}
