//! The CPU rasterizer: plain Rust over slices, generic over the float type (f32 in the Burn
//! op, f64 in the finite-difference tests). Stages, each its own module, mirror the GPU kernels:
//! [`project`] → [`bins`] (tile intersections + depth order) → [`raster`] forward; backward:
//! [`raster`] backward → per-Gaussian reduction → [`project`] backward.

pub mod bins;
pub mod lanes;
pub mod project;
pub mod raster;
pub mod real;

use crate::capture::Camera;
use crate::splat::constants::{isect, proj};
pub use bins::{TileBins, TileGrid};
pub use lanes::CpuSimd;
pub use project::RecordGrad;
pub use raster::OutputLayout;
pub use real::Real;

/// Compositing mode (gsplat `rasterize_mode`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RasterMode {
    /// Plain 3DGS: the opacity is used as given.
    #[default]
    Classic,
    /// Opacity times `sqrt(det Σ2D / det(Σ2D + EPS2D·I))`, so the 0.3 px dilation does not
    /// brighten sub-pixel splats (Mip-Splatting's 2-D filter).
    Antialiased,
}

/// How the Gaussians' 3-D shapes are given.
#[derive(Debug, Clone, Copy)]
pub enum Shape<'a, F> {
    /// Rotations as quaternions `(w, x, y, z)` `[N, 4]` of any non-zero norm (normalised
    /// inside, as gsplat) and *activated* scales `[N, 3]` (positive, world units; not
    /// log-scales): `Σ = R(q̂)·diag(s)²·R(q̂)ᵀ`.
    QuatScale { quats: &'a [F], scales: &'a [F] },
    /// World-space covariances `[N, 6]`, the upper triangle `(xx, xy, xz, yy, yz, zz)` of a
    /// symmetric positive-definite `Σ` (gsplat's `covars`). Its gradient is with respect to
    /// those six numbers (an off-diagonal entry stands for both `Σᵢⱼ` and `Σⱼᵢ`).
    Covariance { covars: &'a [F] },
}

impl<F> Shape<'_, F> {
    /// Values per Gaussian of the shape's gradient: quaternion then scales (4 + 3), or the
    /// covariance (6).
    pub fn grad_lanes(&self) -> usize {
        match self {
            Shape::QuatScale { .. } => 7,
            Shape::Covariance { .. } => 6,
        }
    }
}

/// The Gaussians and background of one render, as flat row-major slices.
///
/// `opacities` are activated (in `[0, 1]`). `features` is `[N, channels]`, `background` is
/// `[channels]`.
#[derive(Debug, Clone, Copy)]
pub struct Scene<'a, F> {
    pub means: &'a [F],
    pub shape: Shape<'a, F>,
    pub opacities: &'a [F],
    pub features: &'a [F],
    pub channels: usize,
    pub background: &'a [F],
}

impl<F> Scene<'_, F> {
    pub fn len(&self) -> usize {
        self.opacities.len()
    }

    pub fn is_empty(&self) -> bool {
        self.opacities.is_empty()
    }

    /// Checks that all slices agree with `len()` and `channels`.
    pub fn check(&self) -> crate::Result<()> {
        let n = self.len();
        let c = self.channels;
        let bad = |what: &str, got: usize, want: usize| {
            crate::Error::invalid(
                format!("splat input `{what}`"),
                format!("{want} values for {n} Gaussians and {c} channels, got {got}"),
            )
        };
        let mut lengths = vec![
            ("means", self.means.len(), 3 * n),
            ("features", self.features.len(), c * n),
            ("background", self.background.len(), c),
        ];
        match self.shape {
            Shape::QuatScale { quats, scales } => {
                lengths.push(("quats", quats.len(), 4 * n));
                lengths.push(("scales", scales.len(), 3 * n));
            }
            Shape::Covariance { covars } => lengths.push(("covars", covars.len(), 6 * n)),
        }
        for (what, got, want) in lengths {
            if got != want {
                return Err(bad(what, got, want));
            }
        }
        if c == 0 {
            return Err(crate::Error::invalid(
                "splat features",
                "at least one channel",
            ));
        }
        Ok(())
    }
}

/// A [`Camera`] in the rasterizer's float type.
#[derive(Debug, Clone, Copy)]
pub struct CameraParams<F> {
    /// World-to-camera rotation, row-major.
    pub rotation: [[F; 3]; 3],
    pub translation: [F; 3],
    pub fx: F,
    pub fy: F,
    pub cx: F,
    pub cy: F,
    pub width: u32,
    pub height: u32,
    pub near: F,
    pub far: F,
}

impl<F: Real> CameraParams<F> {
    pub fn from_camera(cam: &Camera) -> Self {
        let r = cam.rotation; // glam: column-major; r.col(j)[i] = R[i][j]
        let mut rotation = [[F::zero(); 3]; 3];
        for (i, row) in rotation.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v = F::c(r.col(j)[i] as f64);
            }
        }
        let t = cam.translation;
        Self {
            rotation,
            translation: [F::c(t.x as f64), F::c(t.y as f64), F::c(t.z as f64)],
            fx: F::c(cam.fx as f64),
            fy: F::c(cam.fy as f64),
            cx: F::c(cam.cx as f64),
            cy: F::c(cam.cy as f64),
            width: cam.width,
            height: cam.height,
            near: F::c(cam.near as f64),
            far: F::c(cam.far as f64),
        }
    }
}

/// Options of one render.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub struct RenderOptions {
    pub mode: RasterMode,
    /// Also composite camera depth as an extra channel (no background) → expected depth.
    pub depth: bool,
    /// SIMD lane groups in the CPU rasterizer (ignored by the wgpu kernels).
    #[serde(default)]
    pub simd: CpuSimd,
}

impl RenderOptions {
    /// Composited channels: the features, then depth if enabled.
    pub fn raster_channels(&self, feature_channels: usize) -> usize {
        feature_channels + usize::from(self.depth)
    }
}

/// Everything the forward pass computes and the backward pass reuses.
pub struct Forward<F> {
    /// `[N, proj::LANES]`.
    pub projected: Vec<F>,
    pub bins: TileBins,
    /// Flat, in [`raster::OutputLayout`]: features `[H·W, C]`, depth `[H·W]` if enabled, alpha `[H·W]`.
    pub rendered: Vec<F>,
    pub final_t: Vec<F>,
    pub pixel_ends: Vec<u32>,
}

/// Borrowed view of a [`Forward`] (what the Burn op keeps between forward and backward).
#[derive(Clone, Copy)]
pub struct ForwardView<'a, F> {
    pub projected: &'a [F],
    pub bins: &'a TileBins,
    pub final_t: &'a [F],
    pub pixel_ends: &'a [u32],
}

impl<F> Forward<F> {
    pub fn view(&self) -> ForwardView<'_, F> {
        ForwardView {
            projected: &self.projected,
            bins: &self.bins,
            final_t: &self.final_t,
            pixel_ends: &self.pixel_ends,
        }
    }
}

fn pack_scene<F: Real>(
    scene: &Scene<'_, F>,
    projected: &[F],
    bins: &TileBins,
    opts: RenderOptions,
) -> raster::Packed<F> {
    let c = scene.channels;
    let ch = opts.raster_channels(c);
    raster::pack(projected, bins, ch, |g, out| {
        out[..c].copy_from_slice(&scene.features[g * c..(g + 1) * c]);
        if opts.depth {
            out[c] = projected[g * proj::LANES + proj::DEPTH];
        }
    })
}

/// Renders `scene` from `cam`. Slices must agree ([`Scene::check`]).
pub fn forward<F: Real>(
    scene: &Scene<'_, F>,
    cam: &CameraParams<F>,
    opts: RenderOptions,
) -> Forward<F> {
    let grid = TileGrid::new(cam.width, cam.height);
    let projected = project::project_forward(scene, cam, opts.mode);
    let bins = bins::bin_tiles(&projected, grid);
    let packed = pack_scene(scene, &projected, &bins, opts);
    let out = raster::rasterize_forward(
        &packed,
        &bins,
        grid,
        cam.width,
        cam.height,
        scene.background,
        opts.simd,
    );
    Forward {
        projected,
        bins,
        rendered: out.rendered,
        final_t: out.final_t,
        pixel_ends: out.pixel_ends,
    }
}

/// Gradients of a scalar loss with respect to every input of [`forward`].
#[derive(Debug, Clone, Default)]
pub struct Gradients<F> {
    pub means: Vec<F>,
    /// `[N, 4]` and `[N, 3]` for [`Shape::QuatScale`] input, else empty.
    pub quats: Vec<F>,
    pub scales: Vec<F>,
    /// `[N, 6]` for [`Shape::Covariance`] input, else empty.
    pub covars: Vec<F>,
    pub opacities: Vec<F>,
    pub features: Vec<F>,
    pub background: Vec<F>,
    /// Per Gaussian `‖∂L/∂mean2d‖` (pixels), the screen-space statistic used for densification.
    pub mean2d_norm: Vec<F>,
}

/// Backward pass: `v_rendered` is `∂L/∂rendered` (same [`raster::OutputLayout`] as `rendered`).
pub fn backward<F: Real>(
    scene: &Scene<'_, F>,
    cam: &CameraParams<F>,
    opts: RenderOptions,
    fwd: ForwardView<'_, F>,
    v_rendered: &[F],
) -> Gradients<F> {
    let n = scene.len();
    let c = scene.channels;
    let ch = opts.raster_channels(c);
    let grid = TileGrid::new(cam.width, cam.height);
    let packed = pack_scene(scene, fwd.projected, fwd.bins, opts);
    let (isect_grads, v_background) = raster::rasterize_backward(
        &packed,
        fwd.bins,
        grid,
        cam.width,
        cam.height,
        scene.background,
        fwd.final_t,
        fwd.pixel_ends,
        v_rendered,
        opts.simd,
    );

    // Reduce per-intersection records per Gaussian, in intersection order (deterministic).
    let lanes = raster::grad_lanes(ch);
    let mut record_grads = vec![RecordGrad::<F>::default(); n];
    let mut features = vec![F::zero(); n * c];
    for (m, &g) in fwd.bins.gid_from_isect.iter().enumerate() {
        let g = g as usize;
        let r = &isect_grads[m * lanes..(m + 1) * lanes];
        let acc = &mut record_grads[g];
        acc.mean2d[0] += r[isect::MEAN_X];
        acc.mean2d[1] += r[isect::MEAN_Y];
        acc.conic[0] += r[isect::CONIC_A];
        acc.conic[1] += r[isect::CONIC_B];
        acc.conic[2] += r[isect::CONIC_C];
        acc.opacity += r[isect::OPACITY];
        for k in 0..c {
            features[g * c + k] += r[isect::GRAD_LANES + k];
        }
        if opts.depth {
            acc.depth += r[isect::GRAD_LANES + c];
        }
    }
    let mean2d_norm = record_grads
        .iter()
        .map(|r| (r.mean2d[0] * r.mean2d[0] + r.mean2d[1] * r.mean2d[1]).sqrt())
        .collect();

    let mut means = vec![F::zero(); 3 * n];
    let mut opacities = vec![F::zero(); n];
    let k = scene.shape.grad_lanes();
    let mut shape = vec![F::zero(); k * n];
    project::project_backward(
        scene,
        cam,
        opts.mode,
        fwd.projected,
        &record_grads,
        project::ProjectGrads {
            means: &mut means,
            shape: &mut shape,
            opacities: &mut opacities,
        },
    );
    let (quats, scales, covars) = match scene.shape {
        Shape::QuatScale { .. } => {
            let quats = shape.chunks(k).flat_map(|g| g[..4].to_vec()).collect();
            let scales = shape.chunks(k).flat_map(|g| g[4..].to_vec()).collect();
            (quats, scales, Vec::new())
        }
        Shape::Covariance { .. } => (Vec::new(), Vec::new(), shape),
    };
    Gradients {
        means,
        quats,
        scales,
        covars,
        opacities,
        features,
        background: v_background,
        mean2d_norm,
    }
}
