//! Every constant of the rasterizer, in one place, pinned to gsplat 1.5.3 "classic"
//! (`gsplat/cuda/csrc/ProjectionEWA3DGSFused.cu`, `RasterizeToPixels3DGS{Fwd,Bwd}.cu`,
//! `gsplat/cuda/_torch_impl.py`). The CPU path and the CubeCL kernels both read these.

/// Side of a square screen tile in pixels (gsplat `tile_size`).
pub const TILE_SIZE: u32 = 16;

/// Per-Gaussian alpha clamp: `α = min(MAX_ALPHA, o·e^{−σ})`. gsplat ≤ 1.5.3 uses 0.999
/// (gsplat main/1.6 and the Inria code use 0.99).
pub const MAX_ALPHA: f64 = 0.999;

/// Contributions with `α < ALPHA_THRESHOLD` are skipped; Gaussians whose (compensated) opacity
/// is below it are culled at projection.
pub const ALPHA_THRESHOLD: f64 = 1.0 / 255.0;

/// A pixel stops when the transmittance after the next Gaussian would be `≤` this; that
/// Gaussian is excluded.
pub const TRANSMITTANCE_THRESHOLD: f64 = 1e-4;

/// Low-pass "dilation" added to the diagonal of every 2-D covariance, in px² (gsplat `eps2d`).
pub const EPS2D: f64 = 0.3;

/// Largest extent of a splat in standard deviations (gsplat's `3.33`). The CUDA kernel shrinks
/// it to `sqrt(2 ln(o / ALPHA_THRESHOLD))` when that is smaller; both give the same image.
pub const EXTENT_SIGMAS: f64 = 3.33;

/// The projected centre's x/z and y/z are clamped to the image border plus this fraction of
/// `tan(fov/2)` when building the EWA Jacobian (so `1.3·tan(fov/2)` for a centred principal point).
pub const FOV_CLAMP_MARGIN: f64 = 0.3;

/// Lanes of one projected-Gaussian record (`[N, PROJ_LANES]`, saved for the backward pass).
pub mod proj {
    /// Projected centre, pixels.
    pub const MEAN_X: usize = 0;
    pub const MEAN_Y: usize = 1;
    /// Upper triangle of the inverse dilated 2-D covariance: σ = ½a·dx² + b·dx·dy + ½c·dy².
    pub const CONIC_A: usize = 2;
    pub const CONIC_B: usize = 3;
    pub const CONIC_C: usize = 4;
    /// Camera-space z.
    pub const DEPTH: usize = 5;
    /// Opacity used by the compositor (times the compensation in antialiased mode).
    pub const OPACITY: usize = 6;
    /// Screen extent in whole pixels per axis; both 0 means culled.
    pub const RADIUS_X: usize = 7;
    pub const RADIUS_Y: usize = 8;
    /// `sqrt(det Σ2D / det(Σ2D + EPS2D·I))` (antialiased mode's opacity factor; 1 if unused).
    pub const COMPENSATION: usize = 9;
    /// Number of lanes.
    pub const LANES: usize = 10;
}

/// Lanes of one per-intersection geometry record (tile order) used by the rasterizer.
pub mod isect {
    pub const MEAN_X: usize = 0;
    pub const MEAN_Y: usize = 1;
    pub const CONIC_A: usize = 2;
    pub const CONIC_B: usize = 3;
    pub const CONIC_C: usize = 4;
    pub const OPACITY: usize = 5;
    /// Number of lanes of a per-intersection *gradient* record before its channel lanes.
    pub const GRAD_LANES: usize = 6;
    /// `σmax = ln(o / ALPHA_THRESHOLD) + REACH_MARGIN`: where `σ > σmax`, `α < ALPHA_THRESHOLD`
    /// for sure, so the rasterizer only visits pixels inside the ellipse `σ ≤ σmax`.
    pub const SIGMA_MAX: usize = 6;
    /// `√(2·Σyy·σmax)`: the ellipse's vertical half-extent in pixels (`Σ` = dilated 2-D covariance).
    pub const REACH_Y: usize = 7;
    /// Number of geometry lanes.
    pub const GEOM_LANES: usize = 8;
}

/// Safety margin (in σ units) of the conservative per-row / per-pixel skip test; far above the
/// float rounding of σ, so the skip never drops a contribution the exact test would keep.
pub const REACH_MARGIN: f64 = 1e-2;
