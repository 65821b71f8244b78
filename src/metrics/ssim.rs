//! SSIM as 3D Gaussian Splatting computes it for training (`1 − SSIM` loss) and evaluation
//! (`gaussian-splatting/utils/loss_utils.py::ssim`, Kerbl et al. 2023).
//!
//! For each channel, with `G` the normalised 11×11 Gaussian window (σ = 1.5) applied as a
//! "same" correlation with zero padding (`F.conv2d(padding=5, groups=C)`):
//! `μx = G∗x`, `σx² = G∗x² − μx²`, `σxy = G∗(xy) − μx μy`,
//! `SSIM = mean over all pixels and channels of
//! ((2μxμy + C1)(2σxy + C2)) / ((μx² + μy² + C1)(σx² + σy² + C2))`, `C1 = 0.01²`, `C2 = 0.03²`.
//! The 2-D window is separable (`G = g gᵀ`), so the five filtered planes are two 1-D blurs of
//! one stacked tensor.

use super::check_pair;
use crate::Result;
use burn::tensor::{Device, Tensor};

/// Window width of the 3DGS SSIM.
pub const SSIM_WINDOW: usize = 11;
/// Standard deviation of the 3DGS SSIM window, pixels.
pub const SSIM_SIGMA: f64 = 1.5;
/// `(K1·L)²` with `K1 = 0.01`, data range `L = 1`.
pub const SSIM_C1: f64 = 0.01 * 0.01;
/// `(K2·L)²` with `K2 = 0.03`, data range `L = 1`.
pub const SSIM_C2: f64 = 0.03 * 0.03;

/// The normalised 1-D Gaussian `g_i ∝ exp(−(i − 5)² / (2σ²))`, `i = 0..11`.
pub fn gaussian_window() -> [f32; SSIM_WINDOW] {
    let half = (SSIM_WINDOW / 2) as f64;
    let raw: [f64; SSIM_WINDOW] = std::array::from_fn(|i| {
        let x = i as f64 - half;
        (-x * x / (2.0 * SSIM_SIGMA * SSIM_SIGMA)).exp()
    });
    let total: f64 = raw.iter().sum();
    raw.map(|v| (v / total) as f32)
}

/// Separable Gaussian blur of `x [N, H, W]` with zero padding ("same" size):
/// `y = Σ_k g_k · x_pad[k .. k + n]` along each axis. Eleven slices and scaled sums per axis:
/// Burn ndarray's depthwise `conv2d` backward (`conv_transpose2d`) is far slower than this.
fn gaussian_blur(x: Tensor<3>, device: &Device) -> Tensor<3> {
    let g = gaussian_window();
    let pad = SSIM_WINDOW / 2;
    let blur_axis = |x: Tensor<3>, dim: usize| -> Tensor<3> {
        let mut dims = x.dims();
        let n = dims[dim];
        dims[dim] = pad;
        let zeros = Tensor::<3>::zeros(dims, device);
        let padded = Tensor::cat(vec![zeros.clone(), x, zeros], dim);
        let mut acc: Option<Tensor<3>> = None;
        for (k, &gk) in g.iter().enumerate() {
            let term = padded.clone().narrow(dim, k, n).mul_scalar(gk);
            acc = Some(match acc {
                Some(a) => a + term,
                None => term,
            });
        }
        acc.expect("an 11-tap window")
    };
    let x = blur_axis(x, 1);
    blur_axis(x, 2)
}

/// 3DGS SSIM of two `[H, W, C]` images in [0, 1], as a one-element tensor (module docs give
/// the formula). Differentiable in both images; the training loss is `1 − ssim(pred, gt)`.
pub fn ssim(pred: Tensor<3>, target: Tensor<3>) -> Result<Tensor<1>> {
    check_pair("ssim", &pred, &target)?;
    let device = pred.device();
    let x = pred.permute([2, 0, 1]);
    let y = target.permute([2, 0, 1]);
    let stacked = Tensor::cat(
        vec![
            x.clone(),
            y.clone(),
            x.clone() * x.clone(),
            y.clone() * y.clone(),
            x * y,
        ],
        0,
    );
    let mut planes = gaussian_blur(stacked, &device).chunk(5, 0).into_iter();
    let mut next = || planes.next().expect("chunk(5) yields five planes");
    let (mu_x, mu_y, xx, yy, xy) = (next(), next(), next(), next(), next());
    let mu_xx = mu_x.clone() * mu_x.clone();
    let mu_yy = mu_y.clone() * mu_y.clone();
    let mu_xy = mu_x * mu_y;
    let var_x = xx - mu_xx.clone();
    let var_y = yy - mu_yy.clone();
    let cov = xy - mu_xy.clone();
    let numerator =
        (mu_xy.mul_scalar(2.0).add_scalar(SSIM_C1)) * cov.mul_scalar(2.0).add_scalar(SSIM_C2);
    let denominator = (mu_xx + mu_yy).add_scalar(SSIM_C1) * (var_x + var_y).add_scalar(SSIM_C2);
    Ok((numerator / denominator).mean())
}
