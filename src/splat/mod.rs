//! The differentiable Gaussian rasterizer (gsplat 1.5.3 "classic" semantics).
//!
//! [`render`] composites Gaussians (`means [N,3]`, unit-or-not quaternions `(w,x,y,z) [N,4]`,
//! **activated** scales `[N,3]` (world units, > 0 — not log-scales) — or, with
//! [`render_covariances`], covariances `[N,6]` or rotation matrices `[N,3,3]` with scales —
//! activated opacities `[N]`,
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
pub use op::{ShapeInput, SplatBackend};

use crate::capture::Camera;
use crate::{Error, Result};
use burn::backend::Dispatch;
use burn::tensor::{Bool, Int, Tensor, TensorData};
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
        check_shapes(
            self.len(),
            &[
                ("means", self.means.dims().to_vec(), 3),
                ("quats", self.quats.dims().to_vec(), 4),
                ("scales", self.scales.dims().to_vec(), 3),
            ],
            &self.features,
            background,
        )
    }
}

/// Checks `[n, width]` inputs and `features [n, C]`, `background [C]` with `C ≥ 1` (`n` is the
/// number of opacities).
fn check_shapes(
    n: usize,
    inputs: &[(&str, Vec<usize>, usize)],
    features: &Tensor<2>,
    background: &Tensor<1>,
) -> Result<()> {
    let c = features.dims()[1];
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
    for (what, dims, width) in inputs {
        expect(what, dims.clone(), vec![n, *width])?;
    }
    expect("features", features.dims().to_vec(), vec![n, c])?;
    expect("background", background.dims().to_vec(), vec![c])?;
    if c == 0 {
        return Err(Error::invalid(
            "splat input `features`",
            "at least one channel (C ≥ 1)",
        ));
    }
    Ok(())
}

/// A set of 3-D Gaussians whose shapes are world-space covariances (gsplat's `covars`).
#[derive(Debug, Clone)]
pub struct CovarianceGaussians {
    pub means: Tensor<2>,
    /// `[N, 6]`: the upper triangle `(xx, xy, xz, yy, yz, zz)` of each symmetric
    /// positive-definite `Σ` (others are culled). The gradient of an off-diagonal entry
    /// counts it for both `Σᵢⱼ` and `Σⱼᵢ`.
    pub covars: Tensor<2>,
    pub opacities: Tensor<1>,
    pub features: Tensor<2>,
}

impl CovarianceGaussians {
    /// Gaussians given by rotation matrices `[N, 3, 3]` and activated scales `[N, 3]`:
    /// `Σ = R·diag(s)²·Rᵀ`, built with tensor ops, so gradients reach `rotations` and `scales`.
    /// (A rotation need not be exactly orthonormal; `Σ` is whatever this product gives.)
    pub fn from_rotations(
        means: Tensor<2>,
        rotations: Tensor<3>,
        scales: Tensor<2>,
        opacities: Tensor<1>,
        features: Tensor<2>,
    ) -> Result<Self> {
        let n = opacities.dims()[0];
        let bad = |what: &str, want: String, got: Vec<usize>| {
            Error::invalid(
                format!("splat input `{what}`"),
                format!("shape {want} (N = {n} Gaussians), got {got:?}"),
            )
        };
        if rotations.dims() != [n, 3, 3] {
            return Err(bad(
                "rotations",
                format!("[{n}, 3, 3]"),
                rotations.dims().to_vec(),
            ));
        }
        if scales.dims() != [n, 3] {
            return Err(bad("scales", format!("[{n}, 3]"), scales.dims().to_vec()));
        }
        let device = means.device();
        // (R·diag(s²))ᵢₖ = Rᵢₖ·sₖ², then Σ = (R·diag(s²))·Rᵀ.
        let s2 = (scales.clone() * scales).reshape([n, 1, 3]);
        let sigma = (rotations.clone() * s2).matmul(rotations.swap_dims(1, 2));
        let upper =
            Tensor::<1, Int>::from_data(TensorData::new(vec![0i64, 1, 2, 4, 5, 8], [6]), &device);
        let covars = sigma.reshape([n, 9]).select(1, upper);
        Ok(Self {
            means,
            covars,
            opacities,
            features,
        })
    }

    fn len(&self) -> usize {
        self.opacities.dims()[0]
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
    let device = gaussians.means.device();
    let shape = ShapeTensors {
        quats: gaussians.quats.clone(),
        scales: gaussians.scales.clone(),
        covars: Tensor::zeros([1, 6], &device),
        input: ShapeInput::QuatScale,
    };
    render_shapes(
        &gaussians.means,
        shape,
        &gaussians.opacities,
        &gaussians.features,
        camera,
        background,
        options,
    )
}

/// Renders Gaussians given by covariances (or, through
/// [`CovarianceGaussians::from_rotations`], by rotation matrices and scales); otherwise as
/// [`render`].
pub fn render_covariances(
    gaussians: &CovarianceGaussians,
    camera: &Camera,
    background: Tensor<1>,
    options: RenderOptions,
) -> Result<SplatOutput> {
    check_shapes(
        gaussians.len(),
        &[
            ("means", gaussians.means.dims().to_vec(), 3),
            ("covars", gaussians.covars.dims().to_vec(), 6),
        ],
        &gaussians.features,
        &background,
    )?;
    let device = gaussians.means.device();
    let shape = ShapeTensors {
        quats: Tensor::zeros([1, 4], &device),
        scales: Tensor::zeros([1, 3], &device),
        covars: gaussians.covars.clone(),
        input: ShapeInput::Covariance,
    };
    render_shapes(
        &gaussians.means,
        shape,
        &gaussians.opacities,
        &gaussians.features,
        camera,
        background,
        options,
    )
}

/// The op's shape inputs: the ones `input` names, and placeholders for the others.
struct ShapeTensors {
    quats: Tensor<2>,
    scales: Tensor<2>,
    covars: Tensor<2>,
    input: ShapeInput,
}

fn render_shapes(
    means: &Tensor<2>,
    shape: ShapeTensors,
    opacities: &Tensor<1>,
    features: &Tensor<2>,
    camera: &Camera,
    background: Tensor<1>,
    options: RenderOptions,
) -> Result<SplatOutput> {
    camera.validate()?;
    let n = opacities.dims()[0];
    let c = features.dims()[1];
    let device = means.device();
    check_backend(&device)?;
    let mut probe = Tensor::<1>::zeros([n], &device);
    if device.is_autodiff() {
        probe = probe.require_grad();
    }
    let inputs = SplatInputsPrimitive::<Dispatch> {
        means: means.clone().into_dispatch(),
        quats: shape.quats.into_dispatch(),
        scales: shape.scales.into_dispatch(),
        covars: shape.covars.into_dispatch(),
        opacities: opacities.clone().into_dispatch(),
        features: features.clone().into_dispatch(),
        background: background.into_dispatch(),
        grad2d_probe: probe.clone().into_dispatch(),
    };
    let fwd = <Dispatch as SplatBackend>::splat_forward(inputs, shape.input, *camera, options);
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
