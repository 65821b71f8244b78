//! The differentiable Gaussian rasterizer (gsplat 1.5.3 "classic" semantics).
//!
//! [`render`] composites Gaussians (`means [N,3]`, unit-or-not quaternions `(w,x,y,z) [N,4]`,
//! **activated** scales `[N,3]` (world units, > 0 — not log-scales), activated opacities `[N]`,
//! features `[N,C]` for any `C ≥ 1`) seen by a [`Camera`] over a background `[C]`, and returns
//! the features `[H,W,C]`, alpha `[H,W]`, optionally expected depth `[H,W]`, and per-Gaussian
//! statistics. Gradients reach every input through Burn's autodiff.
//!
//! Pipeline (each stage a module of [`cpu`]; a GPU implementation mirrors them): project →
//! tile intersections + depth sort → rasterize forward; backward: rasterize backward →
//! per-Gaussian reduction → project backward. Constants in [`constants`].
//!
//! Invalid Gaussians — any non-finite value, a non-positive scale, a zero quaternion — are
//! culled (contribute nothing, get zero gradients); they never produce a NaN image.
//!
//! Use (on `Device::ndarray().autodiff()` for training):
//! ```text
//! let out = splat::render(&gaussians, &camera, background, RenderOptions::default())?;
//! let loss = (out.features - target).abs().mean();
//! let grads = loss.backward();
//! let v_means = gaussians.means.grad(&grads);          // also quats, scales, opacities, features
//! let grad2d = out.grad2d_probe.grad(&grads);           // ‖∂L/∂mean2d‖ per Gaussian, pixels
//! ```
//!
//! For a GPU port: the op is [`op::SplatBackend`]; its forward returns the buffers the backward
//! consumes ([`op::SplatForwardPrimitive`]: projected records `[N, constants::proj::LANES]`,
//! `gid_from_isect`, `tile_offsets`, final transmittance, per-pixel end index), one CubeCL
//! kernel per [`cpu`] stage fills the same buffers, and the `Autodiff` impl is shared.

mod autodiff;
pub mod constants;
pub mod cpu;
#[cfg(feature = "wgpu")]
pub mod cube;
pub mod op;
pub mod sh;

pub use cpu::{CpuSimd, RasterMode, RenderOptions};
pub use op::SplatBackend;

use crate::capture::Camera;
use crate::{Error, Result};
use burn::backend::Dispatch;
use burn::tensor::{Bool, Int, Tensor};
use op::SplatInputsPrimitive;

/// A set of 3-D Gaussians as tensors (see the module doc for shapes and activations).
#[derive(Debug, Clone)]
pub struct Gaussians {
    pub means: Tensor<2>,
    pub quats: Tensor<2>,
    pub scales: Tensor<2>,
    pub opacities: Tensor<1>,
    pub features: Tensor<2>,
}

impl Gaussians {
    pub fn len(&self) -> usize {
        self.opacities.dims()[0]
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Feature channels C.
    pub fn channels(&self) -> usize {
        self.features.dims()[1]
    }

    fn check(&self, background: &Tensor<1>) -> Result<()> {
        let n = self.len();
        let c = self.channels();
        let expect = |what: &str, got: Vec<usize>, want: Vec<usize>| {
            if got == want {
                Ok(())
            } else {
                Err(Error::invalid(
                    format!("splat input `{what}`"),
                    format!("shape {want:?} (N = {n} Gaussians, C = {c} channels), got {got:?}"),
                ))
            }
        };
        expect("means", self.means.dims().to_vec(), vec![n, 3])?;
        expect("quats", self.quats.dims().to_vec(), vec![n, 4])?;
        expect("scales", self.scales.dims().to_vec(), vec![n, 3])?;
        expect("features", self.features.dims().to_vec(), vec![n, c])?;
        expect("background", background.dims().to_vec(), vec![c])?;
        if c == 0 {
            return Err(Error::invalid(
                "splat input `features`",
                "at least one channel (C ≥ 1)",
            ));
        }
        Ok(())
    }
}

/// What [`render`] returns.
#[derive(Debug, Clone)]
pub struct SplatOutput {
    /// `[H, W, C]` composited features, background included (`Σ wᵢ fᵢ + T·bg`).
    pub features: Tensor<3>,
    /// `[H, W]` accumulated opacity `1 − T`.
    pub alpha: Tensor<2>,
    /// `[H, W]` expected depth `Σ wᵢ zᵢ / max(alpha, 1e-10)` (gsplat "ED") when requested.
    pub depth: Option<Tensor<2>>,
    /// `[H, W]` accumulated depth `Σ wᵢ zᵢ` (gsplat "D") when requested.
    pub accumulated_depth: Option<Tensor<2>>,
    /// `[N]` whether each Gaussian survived projection (touches the image).
    pub visible: Tensor<1, Bool>,
    /// `[N, 2]` screen radii in pixels (0 for culled Gaussians).
    pub radii: Tensor<2>,
    /// `[N]` zeros whose gradient (`probe.grad(&grads)`) is the per-Gaussian screen-space
    /// gradient norm `‖∂L/∂mean2d‖`, the densification statistic. Tracked on autodiff devices.
    pub grad2d_probe: Tensor<1>,
    /// `[M]` Gaussian index of each tile intersection (tile-major, depth order).
    pub gid_from_isect: Tensor<1, Int>,
    /// Number of tile intersections M (a cost figure: intersections per pixel = M·256/(H·W)).
    pub num_intersections: usize,
}

/// The backends [`SplatBackend`] is implemented for (ndarray, with or without autodiff).
fn check_backend(device: &burn::tensor::Device) -> Result<()> {
    use burn::backend::DispatchDevice;
    match device.clone().without_autodiff().as_dispatch() {
        DispatchDevice::NdArray(_) => Ok(()),
        #[cfg(feature = "wgpu")]
        DispatchDevice::Cube(_) => Ok(()), // the CubeCL kernels of `cube.rs`
        other => Err(Error::Backend(format!(
            "the Gaussian rasterizer runs on the ndarray backend only so far (got {other:?}); \
             set runtime.backend = \"ndarray\""
        ))),
    }
}

/// Renders `gaussians` from `camera` over `background` (`[C]`).
pub fn render(
    gaussians: &Gaussians,
    camera: &Camera,
    background: Tensor<1>,
    options: RenderOptions,
) -> Result<SplatOutput> {
    gaussians.check(&background)?;
    camera.validate()?;
    let n = gaussians.len();
    let c = gaussians.channels();
    let device = gaussians.means.device();
    check_backend(&device)?;
    let mut probe = Tensor::<1>::zeros([n], &device);
    if device.is_autodiff() {
        probe = probe.require_grad();
    }
    let inputs = SplatInputsPrimitive::<Dispatch> {
        means: gaussians.means.clone().into_dispatch(),
        quats: gaussians.quats.clone().into_dispatch(),
        scales: gaussians.scales.clone().into_dispatch(),
        opacities: gaussians.opacities.clone().into_dispatch(),
        features: gaussians.features.clone().into_dispatch(),
        background: background.into_dispatch(),
        grad2d_probe: probe.clone().into_dispatch(),
    };
    let fwd = <Dispatch as SplatBackend>::splat_forward(inputs, *camera, options);
    let rendered = Tensor::<1>::from_dispatch(fwd.rendered);
    let projected = Tensor::<2>::from_dispatch(fwd.projected);
    let gid_from_isect = Tensor::<1, Int>::from_dispatch(fwd.gid_from_isect);
    let (h, w) = (camera.height as usize, camera.width as usize);
    let hw = h * w;
    // Each output is a contiguous block of the flat buffer (cpu::OutputLayout), so these slices
    // and reshapes are views.
    let features = rendered.clone().narrow(0, 0, hw * c).reshape([h, w, c]);
    let alpha_start = hw * options.raster_channels(c);
    let alpha = rendered.clone().narrow(0, alpha_start, hw).reshape([h, w]);
    let (depth, accumulated_depth) = if options.depth {
        let acc = rendered.narrow(0, hw * c, hw).reshape([h, w]);
        let expected = acc.clone() / alpha.clone().clamp_min(1e-10);
        (Some(expected), Some(acc))
    } else {
        (None, None)
    };
    use constants::proj;
    let radii = projected.slice([0..n, proj::RADIUS_X..proj::RADIUS_Y + 1]);
    let visible = radii
        .clone()
        .slice([0..n, 0..1])
        .reshape([n])
        .greater_elem(0.0);
    let num_intersections = gid_from_isect.dims()[0];
    Ok(SplatOutput {
        features,
        alpha,
        depth,
        accumulated_depth,
        visible,
        radii,
        grad2d_probe: probe,
        gid_from_isect,
        num_intersections,
    })
}
