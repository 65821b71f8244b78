//! The rasterizer on the `Cube` backend (wgpu): host side of the CubeCL kernels in
//! `pica-kernels` (`kernels/src/splat.rs`), stage for stage the CPU pipeline of [`super::cpu`].
//!
//! Forward: project (one unit per Gaussian) → exclusive scan of the per-Gaussian tile counts
//! (one read-back: the intersection count M, to size the key buffers, as gsplat does) → emit
//! `(tile, depth, gid)` keys → bitonic sort over `P = 2^⌈log₂M⌉` keys (`log₂P·(log₂P+1)/2`
//! launches of `P/2` compare-exchanges, `O(P log² P)` work; a radix sort would be `O(P)` but
//! the bitonic network needs no scratch and no atomics and is exact) → tile ranges by binary
//! search → rasterize forward (one 16×16 cube per tile). It returns the same intermediates as
//! the CPU path (projected records, final transmittance, tile-ordered Gaussian ids, tile
//! offsets, per-pixel end index), so the `Autodiff` backward node works unchanged.
//!
//! Backward: rasterize backward (back to front per pixel, per-Gaussian sums by f32 atomic add —
//! the summation order varies, so results agree with the CPU path to rounding, not bit for
//! bit) → background gradient (deterministic tree reduction) → projection backward.
//!
//! Integer outputs are stored as 32-bit (`DType::I32`, values < 2³¹) and read by the kernels
//! as `u32`.

use super::constants::{
    ALPHA_THRESHOLD, EPS2D, EXTENT_SIGMAS, FOV_CLAMP_MARGIN, MAX_ALPHA, TILE_SIZE,
    TRANSMITTANCE_THRESHOLD, proj,
};
use super::cpu::{RasterMode, RenderOptions, TileGrid};
use super::op::{
    ShapeInput, SplatBackend, SplatForwardPrimitive, SplatGradsPrimitive, SplatInputsPrimitive,
};
use crate::capture::Camera;
use burn::backend::TensorMetadata;
use burn::backend::ops::FloatTensorOps;
use burn::backend::tensor::FloatTensor;
use burn::cubecl::client::Client;
use burn::cubecl::features::AtomicUsage;
use burn::cubecl::prelude::*;
use burn::tensor::{DType, FloatDType, Shape};
use burn_cubecl::kernel::into_contiguous;
use burn_cubecl::ops::numeric::{empty_device_contiguous_dtype, zeros_client};
use burn_cubecl::tensor::CubeTensor;
use burn_cubecl::{CubeBackend, CubeDevice};
use pica_kernels::splat::{self as kernels, ProjLayout, params, vgrad};

/// Units per cube of the one-dimensional kernels.
const UNITS: u32 = 256;

/// Whether the default wgpu adapter adds f32 atomically (needed by the backward pass; the
/// OpenGL fallback of wgpu does not, and its atomic adds silently do nothing).
pub fn f32_atomic_add_supported() -> bool {
    let client = CubeDevice::Wgpu(burn::cubecl::wgpu::WgpuDevice::default()).client();
    atomics_ok(&client)
}

fn atomics_ok(client: &Client) -> bool {
    client
        .properties()
        .atomic_type_usage(Type::atomic(f32::elem_type_native()))
        .contains(AtomicUsage::Add)
}

/// The projected-record layout of [`proj`] for the kernels.
fn layout() -> ProjLayout {
    ProjLayout {
        mean_x: proj::MEAN_X,
        mean_y: proj::MEAN_Y,
        conic_a: proj::CONIC_A,
        conic_b: proj::CONIC_B,
        conic_c: proj::CONIC_C,
        depth: proj::DEPTH,
        opacity: proj::OPACITY,
        radius_x: proj::RADIUS_X,
        radius_y: proj::RADIUS_Y,
        compensation: proj::COMPENSATION,
        lanes: proj::LANES,
    }
}

/// The parameter buffer ([`params`]): camera, then the constants of [`super::constants`].
fn param_values(camera: &Camera, mode: RasterMode) -> Vec<f32> {
    let mut p = vec![0.0f32; params::LEN];
    let r = camera.rotation; // glam column-major: r.col(j)[i] = R[i][j]
    for i in 0..3 {
        for j in 0..3 {
            p[params::ROTATION + 3 * i + j] = r.col(j)[i];
        }
    }
    let t = camera.translation;
    p[params::TRANSLATION..params::TRANSLATION + 3].copy_from_slice(&[t.x, t.y, t.z]);
    p[params::FX] = camera.fx;
    p[params::FY] = camera.fy;
    p[params::CX] = camera.cx;
    p[params::CY] = camera.cy;
    p[params::WIDTH] = camera.width as f32;
    p[params::HEIGHT] = camera.height as f32;
    p[params::NEAR] = camera.near;
    p[params::FAR] = camera.far;
    p[params::EPS2D] = EPS2D as f32;
    p[params::EXTENT_SIGMAS] = EXTENT_SIGMAS as f32;
    p[params::FOV_CLAMP_MARGIN] = FOV_CLAMP_MARGIN as f32;
    p[params::ALPHA_THRESHOLD] = ALPHA_THRESHOLD as f32;
    p[params::MAX_ALPHA] = MAX_ALPHA as f32;
    p[params::TRANSMITTANCE_THRESHOLD] = TRANSMITTANCE_THRESHOLD as f32;
    p[params::ANTIALIASED] = match mode {
        RasterMode::Classic => 0.0,
        RasterMode::Antialiased => 1.0,
    };
    p
}

/// `t` as contiguous f32.
fn f32_contiguous(t: CubeTensor) -> CubeTensor {
    let t = if t.dtype == DType::F32 {
        t
    } else {
        CubeBackend::float_cast(t, FloatDType::F32)
    };
    into_contiguous(t)
}

/// Allocation helpers on `like`'s device.
struct Alloc {
    client: Client,
    device: CubeDevice,
}

impl Alloc {
    fn of(like: &CubeTensor) -> Self {
        Self {
            client: like.client.clone(),
            device: like.device.clone(),
        }
    }

    fn empty(&self, shape: &[usize], dtype: DType) -> CubeTensor {
        empty_device_contiguous_dtype(
            self.client.clone(),
            self.device.clone(),
            Shape::from(shape.to_vec()),
            dtype,
        )
    }

    fn zeros(&self, shape: &[usize], dtype: DType) -> CubeTensor {
        zeros_client(
            self.client.clone(),
            self.device.clone(),
            Shape::from(shape.to_vec()),
            dtype,
        )
    }

    fn upload(&self, values: &[f32]) -> CubeTensor {
        let handle = self.client.create_from_slice(f32::as_bytes(values));
        CubeTensor::new_contiguous(
            self.client.clone(),
            self.device.clone(),
            Shape::from(vec![values.len()]),
            handle,
            DType::F32,
        )
    }

    /// A one-element stand-in for binding an empty tensor to a kernel (never read).
    fn bindable(&self, t: &CubeTensor) -> CubeTensor {
        if t.shape().num_elements() == 0 {
            self.zeros(&[1], t.dtype)
        } else {
            t.clone()
        }
    }

    fn read_u32(&self, t: &CubeTensor) -> Vec<u32> {
        let bytes = self
            .client
            .read_one(t.handle.clone())
            .expect("splat (wgpu): reading the intersection count failed");
        u32::from_bytes(&bytes).to_vec()
    }
}

fn arg(t: &CubeTensor) -> BufferArg {
    t.clone().into_buffer_arg()
}

/// One-dimensional launch over `n` units.
fn grid_1d(n: usize) -> (CubeCount, CubeDim) {
    let cubes = (n.max(1) as u32).div_ceil(UNITS);
    (CubeCount::Static(cubes, 1, 1), CubeDim::new_1d(UNITS))
}

/// The op's inputs as contiguous f32 buffers (what every kernel indexes).
struct ContiguousInputs {
    means: CubeTensor,
    quats: CubeTensor,
    scales: CubeTensor,
    covars: CubeTensor,
    opacities: CubeTensor,
    features: CubeTensor,
    background: CubeTensor,
}

impl From<SplatInputsPrimitive<CubeBackend>> for ContiguousInputs {
    fn from(inputs: SplatInputsPrimitive<CubeBackend>) -> Self {
        Self {
            means: f32_contiguous(inputs.means),
            quats: f32_contiguous(inputs.quats),
            scales: f32_contiguous(inputs.scales),
            covars: f32_contiguous(inputs.covars),
            opacities: f32_contiguous(inputs.opacities),
            features: f32_contiguous(inputs.features),
            background: f32_contiguous(inputs.background),
        }
    }
}

impl SplatBackend for CubeBackend {
    fn splat_forward(
        inputs: SplatInputsPrimitive<CubeBackend>,
        shape: ShapeInput,
        camera: Camera,
        options: RenderOptions,
    ) -> SplatForwardPrimitive<CubeBackend> {
        let ContiguousInputs {
            means,
            quats,
            scales,
            covars,
            opacities,
            features,
            background,
        } = ContiguousInputs::from(inputs);
        let alloc = Alloc::of(&means);
        let client = alloc.client.clone();
        let n = opacities.shape().num_elements();
        let c = background.shape().num_elements();
        let (w, h) = (camera.width, camera.height);
        let grid = TileGrid::new(w, h);
        let tiles = grid.count();
        let params = alloc.upload(&param_values(&camera, options.mode));
        let layout = layout();

        // Stage 1: projection and per-Gaussian tile counts; the scan gives each Gaussian's
        // first key slot and the total M.
        let projected = alloc.zeros(&[n, proj::LANES], DType::F32);
        let mut m = 0usize;
        let mut rects = alloc.zeros(&[1], DType::U32);
        let mut key_offsets = alloc.zeros(&[1], DType::U32);
        if n > 0 {
            rects = alloc.empty(&[n * 4], DType::U32);
            let counts = alloc.empty(&[n], DType::U32);
            let (count, dim) = grid_1d(n);
            kernels::project_forward::launch(
                &client,
                count,
                dim,
                arg(&means),
                arg(&quats),
                arg(&scales),
                arg(&covars),
                arg(&opacities),
                arg(&alloc.bindable(&features)),
                arg(&params),
                arg(&projected),
                arg(&rects),
                arg(&counts),
                n as u32,
                c as u32,
                grid.tiles_x,
                grid.tiles_y,
                layout,
                TILE_SIZE,
                shape == ShapeInput::Covariance,
            );
            key_offsets = alloc.empty(&[n + 1], DType::U32);
            let total = alloc.empty(&[1], DType::U32);
            kernels::exclusive_scan::launch(
                &client,
                CubeCount::Static(1, 1, 1),
                CubeDim::new_1d(UNITS),
                arg(&counts),
                arg(&key_offsets),
                arg(&total),
                n as u32,
            );
            m = alloc.read_u32(&total)[0] as usize;
        }

        // Stage 2: keys, sort, tile ranges.
        let padded = m.next_power_of_two().max(2);
        let key_tile = alloc.empty(&[padded], DType::U32);
        let key_depth = alloc.empty(&[padded], DType::F32);
        let key_gid = alloc.empty(&[padded], DType::U32);
        if m > 0 {
            let (count, dim) = grid_1d(n);
            kernels::emit_intersections::launch(
                &client,
                count,
                dim,
                arg(&rects),
                arg(&key_offsets),
                arg(&projected),
                arg(&key_tile),
                arg(&key_depth),
                arg(&key_gid),
                n as u32,
                grid.tiles_x,
                layout,
            );
        }
        {
            let (count, dim) = grid_1d(padded - m);
            kernels::fill_key_padding::launch(
                &client,
                count,
                dim,
                arg(&key_tile),
                arg(&key_depth),
                arg(&key_gid),
                m as u32,
                padded as u32,
            );
        }
        if m > 1 {
            let mut k = 2usize;
            while k <= padded {
                let mut j = k / 2;
                while j > 0 {
                    let (count, dim) = grid_1d(padded);
                    kernels::bitonic_step::launch(
                        &client,
                        count,
                        dim,
                        arg(&key_tile),
                        arg(&key_depth),
                        arg(&key_gid),
                        k as u32,
                        j as u32,
                        padded as u32,
                    );
                    j /= 2;
                }
                k *= 2;
            }
        }
        let tile_offsets = alloc.empty(&[tiles + 1], DType::I32);
        let gid_buffer = alloc.empty(&[m.max(1)], DType::I32);
        {
            let (count, dim) = grid_1d((tiles + 1).max(m));
            kernels::tile_ranges::launch(
                &client,
                count,
                dim,
                arg(&key_tile),
                arg(&key_gid),
                arg(&tile_offsets),
                arg(&gid_buffer),
                m as u32,
                tiles as u32,
            );
        }

        // Stage 3: rasterize.
        let stride = options.raster_channels(c) + 1;
        let (wu, hu) = (w as usize, h as usize);
        // Flat, in `cpu::OutputLayout` (what `splat::render` slices).
        let rendered = alloc.empty(&[hu * wu * stride], DType::F32);
        let final_t = alloc.empty(&[hu, wu], DType::F32);
        let pixel_ends = alloc.empty(&[hu, wu], DType::I32);
        kernels::rasterize_forward::launch(
            &client,
            CubeCount::Static(grid.tiles_x, grid.tiles_y, 1),
            CubeDim::new_2d(TILE_SIZE, TILE_SIZE),
            arg(&alloc.bindable(&projected)),
            arg(&alloc.bindable(&features)),
            arg(&background),
            arg(&gid_buffer),
            arg(&tile_offsets),
            arg(&params),
            arg(&rendered),
            arg(&final_t),
            arg(&pixel_ends),
            c as u32,
            w,
            h,
            grid.tiles_x,
            layout,
            TILE_SIZE,
            options.depth,
        );
        let gid_from_isect = if m == 0 {
            alloc.empty(&[0], DType::I32)
        } else {
            gid_buffer
        };
        SplatForwardPrimitive {
            rendered,
            projected,
            final_t,
            gid_from_isect,
            tile_offsets,
            pixel_ends,
        }
    }

    fn splat_backward(
        inputs: SplatInputsPrimitive<CubeBackend>,
        forward: SplatForwardPrimitive<CubeBackend>,
        v_rendered: FloatTensor<CubeBackend>,
        shape: ShapeInput,
        camera: Camera,
        options: RenderOptions,
    ) -> SplatGradsPrimitive<CubeBackend> {
        let ContiguousInputs {
            means,
            quats,
            scales,
            covars,
            opacities,
            features,
            background,
        } = ContiguousInputs::from(inputs);
        let v_rendered = f32_contiguous(v_rendered);
        let alloc = Alloc::of(&means);
        let client = alloc.client.clone();
        assert!(
            atomics_ok(&client),
            "splat (wgpu): this adapter has no f32 atomic add, which the backward pass needs \
             (wgpu's OpenGL fallback lacks it); install a Vulkan driver (Debian: \
             mesa-vulkan-drivers) or use the ndarray backend"
        );
        let n = opacities.shape().num_elements();
        let c = background.shape().num_elements();
        let ch = options.raster_channels(c);
        let (w, h) = (camera.width, camera.height);
        let (wu, hu) = (w as usize, h as usize);
        let grid = TileGrid::new(w, h);
        let params = alloc.upload(&param_values(&camera, options.mode));
        let layout = layout();
        let m = forward.gid_from_isect.shape().num_elements();

        let v_geom = alloc.zeros(&[n.max(1) * vgrad::LANES], DType::F32);
        let v_features = alloc.zeros(&[n, c], DType::F32);
        if n > 0 && m > 0 {
            let scratch = alloc.empty(&[hu * wu * ch], DType::F32);
            kernels::rasterize_backward::launch(
                &client,
                CubeCount::Static(grid.tiles_x, grid.tiles_y, 1),
                CubeDim::new_2d(TILE_SIZE, TILE_SIZE),
                arg(&forward.projected),
                arg(&features),
                arg(&background),
                arg(&forward.gid_from_isect),
                arg(&forward.tile_offsets),
                arg(&params),
                arg(&forward.final_t),
                arg(&forward.pixel_ends),
                arg(&v_rendered),
                arg(&scratch),
                arg(&v_geom),
                arg(&v_features),
                c as u32,
                w,
                h,
                grid.tiles_x,
                layout,
                TILE_SIZE,
                options.depth,
            );
        }
        let v_background = alloc.empty(&[c], DType::F32);
        kernels::background_grad::launch(
            &client,
            CubeCount::Static(c as u32, 1, 1),
            CubeDim::new_1d(UNITS),
            arg(&forward.final_t),
            arg(&v_rendered),
            arg(&v_background),
            (hu * wu) as u32,
            // Features are interleaved [H·W, C] in the output layout.
            c as u32,
        );

        let v_means = alloc.zeros(&[n, 3], DType::F32);
        // Gradients of the shape inputs have the inputs' shapes (placeholders get zeros).
        let v_quats = alloc.zeros(&quats.shape().to_vec(), DType::F32);
        let v_scales = alloc.zeros(&scales.shape().to_vec(), DType::F32);
        let v_covars = alloc.zeros(&covars.shape().to_vec(), DType::F32);
        let v_opacities = alloc.zeros(&[n], DType::F32);
        let mean2d_norm = alloc.zeros(&[n], DType::F32);
        if n > 0 {
            let (count, dim) = grid_1d(n);
            kernels::project_backward::launch(
                &client,
                count,
                dim,
                arg(&means),
                arg(&quats),
                arg(&scales),
                arg(&covars),
                arg(&opacities),
                arg(&params),
                arg(&forward.projected),
                arg(&v_geom),
                arg(&v_means),
                arg(&v_quats),
                arg(&v_scales),
                arg(&v_covars),
                arg(&v_opacities),
                arg(&mean2d_norm),
                n as u32,
                layout,
                shape == ShapeInput::Covariance,
            );
        }
        SplatGradsPrimitive {
            means: v_means,
            quats: v_quats,
            scales: v_scales,
            covars: v_covars,
            opacities: v_opacities,
            features: v_features,
            background: v_background,
            grad2d_probe: mean2d_norm,
        }
    }
}
