//! The rasterizer as a Burn backend extension: one trait, a host-Rust implementation for the
//! ndarray backend (here), an `Autodiff<B, C>` implementation with the `Backward` node
//! (`splat::autodiff`), and the CubeCL implementation for `Cube` (wgpu, `splat::cube` with the
//! `wgpu` feature).
//!
//! The forward op returns its intermediate buffers (projected records, tile intersections,
//! final transmittance, per-pixel end index) next to the image so that the backward op reuses
//! them and never re-projects or re-sorts. A GPU implementation fills the same buffers.
#![allow(deprecated)] // burn 0.22 marks NdArray deprecated in favour of Flex.

use super::cpu::{self, CameraParams, RenderOptions, Scene, Shape, TileBins};
use crate::capture::Camera;
use burn::backend::ops::{FloatTensorOps, IntTensorOps};
use burn::backend::{
    Backend, BackendTypes, ExtensionType, NdArray, TensorMetadata, backend_extension,
    tensor::{FloatTensor, IntTensor},
};
use burn::tensor::TensorData;

/// Which shape inputs of [`SplatInputsPrimitive`] the op reads (the others are placeholders of
/// any shape, e.g. `[1, 4]`, `[1, 3]`, `[1, 6]`, and get zero gradients of their own shape).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ShapeInput {
    /// `quats [N,4]` and `scales [N,3]`.
    #[default]
    QuatScale,
    /// `covars [N,6]`.
    Covariance,
}

/// Inputs of one render (backend primitives). Shapes: `means [N,3]`; the shape as `quats [N,4]`
/// (w, x, y, z; any non-zero norm) with `scales [N,3]` (activated, > 0), or as `covars [N,6]`
/// (upper triangle xx, xy, xz, yy, yz, zz; see [`ShapeInput`]); `opacities [N]` (activated),
/// `features [N,C]`, `background [C]`, `grad2d_probe [N]` (zeros; its gradient receives the
/// per-Gaussian screen-space gradient norm `‖∂L/∂mean2d‖`).
#[derive(ExtensionType, Clone, Debug)]
pub struct SplatInputsPrimitive<B: Backend> {
    pub means: FloatTensor<B>,
    pub quats: FloatTensor<B>,
    pub scales: FloatTensor<B>,
    pub covars: FloatTensor<B>,
    pub opacities: FloatTensor<B>,
    pub features: FloatTensor<B>,
    pub background: FloatTensor<B>,
    pub grad2d_probe: FloatTensor<B>,
}

/// Forward outputs and the intermediates the backward reuses.
#[derive(ExtensionType, Clone, Debug)]
pub struct SplatForwardPrimitive<B: Backend> {
    /// Flat `[H·W·(C + depth + 1)]` in [`cpu::OutputLayout`]: features `[H·W, C]` (with
    /// background), accumulated depth `[H·W]` if requested, alpha `[H·W]`.
    pub rendered: FloatTensor<B>,
    /// `[N, proj::LANES]` projected records (zeros for culled Gaussians).
    pub projected: FloatTensor<B>,
    /// `[H, W]` transmittance after the last contributing Gaussian.
    pub final_t: FloatTensor<B>,
    /// `[M]` Gaussian index per intersection, tile-major, depth order within a tile.
    pub gid_from_isect: IntTensor<B>,
    /// `[tiles + 1]` start of each tile's range in `gid_from_isect`.
    pub tile_offsets: IntTensor<B>,
    /// `[H, W]` one past the tile-local index of the pixel's last contributing Gaussian.
    pub pixel_ends: IntTensor<B>,
}

/// Gradients of the loss with respect to every input, same shapes as [`SplatInputsPrimitive`].
#[derive(ExtensionType, Clone, Debug)]
pub struct SplatGradsPrimitive<B: Backend> {
    pub means: FloatTensor<B>,
    pub quats: FloatTensor<B>,
    pub scales: FloatTensor<B>,
    pub covars: FloatTensor<B>,
    pub opacities: FloatTensor<B>,
    pub features: FloatTensor<B>,
    pub background: FloatTensor<B>,
    /// `‖∂L/∂mean2d‖` per Gaussian (registered as the gradient of `grad2d_probe`).
    pub grad2d_probe: FloatTensor<B>,
}

/// The differentiable Gaussian rasterizer (gsplat 1.5.3 "classic" semantics; see
/// [`super::constants`]). Shapes are validated by [`super::render`] before this is called.
#[backend_extension(Autodiff, NdArray, Cube: cfg(feature = "wgpu"))]
pub trait SplatBackend: Backend {
    /// Projection, tile binning and compositing.
    fn splat_forward(
        #[extension_type] inputs: SplatInputsPrimitive<Self>,
        shape: ShapeInput,
        camera: Camera,
        options: RenderOptions,
    ) -> SplatForwardPrimitive<Self>;

    /// Rasterization backward then projection backward; `v_rendered` is `∂L/∂rendered`.
    fn splat_backward(
        #[extension_type] inputs: SplatInputsPrimitive<Self>,
        #[extension_type] forward: SplatForwardPrimitive<Self>,
        v_rendered: FloatTensor<Self>,
        shape: ShapeInput,
        camera: Camera,
        options: RenderOptions,
    ) -> SplatGradsPrimitive<Self>;
}

/// Host copy of an ndarray float tensor: a memcpy when it is contiguous f32 (also when shared
/// with the caller, where `into_data` would iterate element by element), else a conversion.
fn floats(t: FloatTensor<NdArray>) -> Vec<f32> {
    if let burn::backend::ndarray::NdArrayTensor::F32(storage) = &t
        && let Some(slice) = storage.view().as_slice()
    {
        return slice.to_vec();
    }
    burn::backend::read_sync(NdArray::float_into_data(t))
        .expect("splat: an ndarray tensor is always readable")
        .try_into_vec_as::<f32>()
        .expect("splat: float tensor converts to f32")
}

/// Host copy of an ndarray int tensor as u32 (the op writes them as i64, values < 2³²).
fn ints(t: IntTensor<NdArray>) -> Vec<u32> {
    if let burn::backend::ndarray::NdArrayTensor::I64(storage) = &t
        && let Some(slice) = storage.view().as_slice()
    {
        return slice.iter().map(|&v| v as u32).collect();
    }
    burn::backend::read_sync(NdArray::int_into_data(t))
        .expect("splat: an ndarray tensor is always readable")
        .try_into_vec_as::<i64>()
        .expect("splat: int tensor converts to i64")
        .into_iter()
        .map(|v| v as u32)
        .collect()
}

fn float_tensor(
    v: Vec<f32>,
    shape: &[usize],
    device: &<NdArray as BackendTypes>::Device,
) -> FloatTensor<NdArray> {
    NdArray::float_from_data(TensorData::new(v, shape.to_vec()), device)
}

fn int_tensor(
    v: &[u32],
    shape: &[usize],
    device: &<NdArray as BackendTypes>::Device,
) -> IntTensor<NdArray> {
    let v: Vec<i64> = v.iter().map(|&x| x as i64).collect();
    NdArray::int_from_data(TensorData::new(v, shape.to_vec()), device)
}

/// Host copies of the inputs (of the shape inputs, only those the op reads).
struct HostInputs {
    means: Vec<f32>,
    quats: Vec<f32>,
    scales: Vec<f32>,
    covars: Vec<f32>,
    shape: ShapeInput,
    opacities: Vec<f32>,
    features: Vec<f32>,
    background: Vec<f32>,
    channels: usize,
}

impl HostInputs {
    fn read(inputs: SplatInputsPrimitive<NdArray>, shape: ShapeInput) -> Self {
        let channels = inputs.background.shape().num_elements();
        let (quats, scales, covars) = match shape {
            ShapeInput::QuatScale => (floats(inputs.quats), floats(inputs.scales), Vec::new()),
            ShapeInput::Covariance => (Vec::new(), Vec::new(), floats(inputs.covars)),
        };
        Self {
            means: floats(inputs.means),
            quats,
            scales,
            covars,
            shape,
            opacities: floats(inputs.opacities),
            features: floats(inputs.features),
            background: floats(inputs.background),
            channels,
        }
    }

    fn scene(&self) -> Scene<'_, f32> {
        Scene {
            means: &self.means,
            shape: match self.shape {
                ShapeInput::QuatScale => Shape::QuatScale {
                    quats: &self.quats,
                    scales: &self.scales,
                },
                ShapeInput::Covariance => Shape::Covariance {
                    covars: &self.covars,
                },
            },
            opacities: &self.opacities,
            features: &self.features,
            channels: self.channels,
            background: &self.background,
        }
    }
}

impl SplatBackend for NdArray {
    fn splat_forward(
        inputs: SplatInputsPrimitive<NdArray>,
        shape: ShapeInput,
        camera: Camera,
        options: RenderOptions,
    ) -> SplatForwardPrimitive<NdArray> {
        let device = inputs.means.device();
        let host = HostInputs::read(inputs, shape);
        let cam = CameraParams::<f32>::from_camera(&camera);
        let fwd = cpu::forward(&host.scene(), &cam, options);
        let (h, w) = (camera.height as usize, camera.width as usize);
        let len = fwd.rendered.len();
        let n = host.opacities.len();
        let m = fwd.bins.num_intersections();
        SplatForwardPrimitive {
            rendered: float_tensor(fwd.rendered, &[len], &device),
            projected: float_tensor(fwd.projected, &[n, super::constants::proj::LANES], &device),
            final_t: float_tensor(fwd.final_t, &[h, w], &device),
            gid_from_isect: int_tensor(&fwd.bins.gid_from_isect, &[m], &device),
            tile_offsets: int_tensor(
                &fwd.bins.tile_offsets,
                &[fwd.bins.tile_offsets.len()],
                &device,
            ),
            pixel_ends: int_tensor(&fwd.pixel_ends, &[h, w], &device),
        }
    }

    fn splat_backward(
        inputs: SplatInputsPrimitive<NdArray>,
        forward: SplatForwardPrimitive<NdArray>,
        v_rendered: FloatTensor<NdArray>,
        shape: ShapeInput,
        camera: Camera,
        options: RenderOptions,
    ) -> SplatGradsPrimitive<NdArray> {
        let device = inputs.means.device();
        let shapes = [
            inputs.means.shape().to_vec(),
            inputs.quats.shape().to_vec(),
            inputs.scales.shape().to_vec(),
            inputs.covars.shape().to_vec(),
            inputs.opacities.shape().to_vec(),
            inputs.features.shape().to_vec(),
            inputs.background.shape().to_vec(),
        ];
        let host = HostInputs::read(inputs, shape);
        let cam = CameraParams::<f32>::from_camera(&camera);
        let projected = floats(forward.projected);
        let final_t = floats(forward.final_t);
        let bins = TileBins {
            gid_from_isect: ints(forward.gid_from_isect),
            tile_offsets: ints(forward.tile_offsets),
        };
        let pixel_ends = ints(forward.pixel_ends);
        let v = floats(v_rendered);
        let view = cpu::ForwardView {
            projected: &projected,
            bins: &bins,
            final_t: &final_t,
            pixel_ends: &pixel_ends,
        };
        let g = cpu::backward(&host.scene(), &cam, options, view, &v);
        let [s_means, s_quats, s_scales, s_covars, s_opac, s_feat, s_bg] = shapes;
        // The shape inputs the op did not read get zeros of their own shape.
        let or_zeros = |v: Vec<f32>, shape: &[usize]| {
            if v.is_empty() {
                vec![0.0; shape.iter().product()]
            } else {
                v
            }
        };
        SplatGradsPrimitive {
            means: float_tensor(g.means, &s_means, &device),
            quats: float_tensor(or_zeros(g.quats, &s_quats), &s_quats, &device),
            scales: float_tensor(or_zeros(g.scales, &s_scales), &s_scales, &device),
            covars: float_tensor(or_zeros(g.covars, &s_covars), &s_covars, &device),
            opacities: float_tensor(g.opacities, &s_opac, &device),
            features: float_tensor(g.features, &s_feat, &device),
            background: float_tensor(g.background, &s_bg, &device),
            grad2d_probe: float_tensor(g.mean2d_norm, &s_opac, &device),
        }
    }
}
