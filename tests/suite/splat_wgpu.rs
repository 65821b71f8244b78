//! The rasterizer's CubeCL kernels on wgpu against the CPU path (`pica::splat` on ndarray), on
//! the same small random scenes: images, alpha and depth within 1e-4, the tile intersection
//! list identical (so the GPU sort reproduces the CPU's (tile, depth, index) order), and every
//! input gradient through `loss.backward()` within 1e-3 of the largest reference value; plus
//! zero Gaussians and culled Gaussians on wgpu.
//!
//! Needs a wgpu adapter with f32 atomic add (on a CPU-only Linux machine: Mesa lavapipe,
//! `apt-get install mesa-vulkan-drivers libvulkan1`). Without one the tests print why and
//! pass — except when `CI=true`, where they fail, so a broken driver install (e.g. wgpu's silent
//! OpenGL fallback, whose f32 atomics do nothing) cannot hide.
#![cfg(feature = "wgpu")]
#![allow(deprecated)] // Device::ndarray

use crate::common;

use burn::tensor::{Device, Tensor, TensorData};
use glam::Vec3;
use pica::capture::Camera;
use pica::splat::{
    CovarianceGaussians, Gaussians, RasterMode, RenderOptions, render, render_covariances,
};
use std::time::Instant;

fn wgpu_device() -> Option<Device> {
    common::wgpu_device("wgpu splat test")
}

// ---------------------------------------------------------------- scenes

/// xorshift64* — deterministic scenes without an RNG crate API.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f32 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        ((self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 40) as f32) / (1u64 << 24) as f32
    }
    fn uniform(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.next()
    }
    fn normal(&mut self) -> f32 {
        let (u, v) = (self.next().max(1e-7), self.next());
        (-2.0 * u.ln()).sqrt() * (2.0 * std::f32::consts::PI * v).cos()
    }
}

#[derive(Clone, Debug)]
struct SceneData {
    means: Vec<f32>,
    quats: Vec<f32>,
    scales: Vec<f32>,
    opacities: Vec<f32>,
    features: Vec<f32>,
    background: Vec<f32>,
    channels: usize,
}

impl SceneData {
    /// `n` Gaussians in front of [`test_camera`], scales 0.03–0.3 (×`size`), opacities in
    /// `[o_lo, 0.95]`.
    fn random(seed: u64, n: usize, channels: usize, size: f32, o_lo: f32) -> Self {
        let mut r = Rng(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1);
        let mut s = SceneData {
            means: vec![],
            quats: vec![],
            scales: vec![],
            opacities: vec![],
            features: vec![],
            background: (0..channels).map(|_| r.uniform(0.0, 1.0)).collect(),
            channels,
        };
        for _ in 0..n {
            s.push(
                [
                    r.uniform(-1.0, 1.0),
                    r.uniform(-0.8, 0.8),
                    r.uniform(-0.8, 0.8),
                ],
                [r.normal(), r.normal(), r.normal(), r.normal()],
                [0; 3].map(|_| size * r.uniform(0.03f32.ln(), 0.3f32.ln()).exp()),
                r.uniform(o_lo, 0.95),
                &(0..channels)
                    .map(|_| r.uniform(0.0, 1.0))
                    .collect::<Vec<_>>(),
            );
        }
        s
    }

    fn push(&mut self, mean: [f32; 3], quat: [f32; 4], scale: [f32; 3], opacity: f32, f: &[f32]) {
        self.means.extend(mean);
        self.quats.extend(quat);
        self.scales.extend(scale);
        self.opacities.push(opacity);
        self.features.extend_from_slice(f);
    }

    fn len(&self) -> usize {
        self.opacities.len()
    }

    /// `[N, 6]` upper triangles of `Σ = R(q̂)·diag(s)²·R(q̂)ᵀ`.
    fn covariances(&self) -> Vec<f32> {
        (0..self.len())
            .flat_map(|i| {
                let q = std::array::from_fn(|k| self.quats[4 * i + k] as f64);
                let s = std::array::from_fn(|k| self.scales[3 * i + k] as f64);
                common::quat_scale_covariance(q, s).1.map(|v| v as f32)
            })
            .collect()
    }
}

/// How a test hands the Gaussians' shapes to the renderer.
#[derive(Clone, Copy, PartialEq)]
enum ShapeAs {
    QuatScale,
    Covariance,
}

fn test_camera(width: u32, height: u32) -> Camera {
    let mut cam = Camera::look_at(
        Vec3::new(0.3, -0.2, -3.0),
        Vec3::ZERO,
        Vec3::new(0.0, -1.0, 0.0),
        0.8,
        width,
        height,
    )
    .unwrap();
    cam.fx *= 1.05;
    cam.cx += 1.3;
    cam.cy -= 0.7;
    cam.far = 100.0;
    cam
}

/// Normal-distributed loss weights.
fn weights(seed: u64, len: usize) -> Vec<f32> {
    let mut r = Rng(seed | 1);
    (0..len).map(|_| r.normal()).collect()
}

fn flat<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    let n = t.shape().num_elements();
    t.reshape([n])
        .into_data()
        .convert::<f32>()
        .to_vec::<f32>()
        .unwrap()
}

// ---------------------------------------------------------------- one run

/// Everything one render + backward produces, as host vectors.
struct Run {
    features: Vec<f32>,
    alpha: Vec<f32>,
    depth: Option<Vec<f32>>,
    radii: Vec<f32>,
    gid_from_isect: Vec<i64>,
    grads: Vec<(&'static str, Vec<f32>)>,
}

/// Renders `data` on `device` (made autodiff here) and back-propagates
/// `L = Σ features·v + Σ alpha·v_alpha (+ Σ accumulated_depth·v_depth)`.
fn run(device: &Device, data: &SceneData, camera: &Camera, opts: RenderOptions) -> Run {
    run_as(device, data, camera, opts, ShapeAs::QuatScale)
}

fn run_as(
    device: &Device,
    data: &SceneData,
    camera: &Camera,
    opts: RenderOptions,
    shape: ShapeAs,
) -> Run {
    let device = device.clone().autodiff();
    let n = data.len();
    let c = data.channels;
    let t2 = |v: &[f32], w: usize| {
        Tensor::<2>::from_data(TensorData::new(v.to_vec(), [n, w]), &device).require_grad()
    };
    let g = Gaussians {
        means: t2(&data.means, 3),
        quats: t2(&data.quats, 4),
        scales: t2(&data.scales, 3),
        opacities: Tensor::<1>::from_data(TensorData::new(data.opacities.clone(), [n]), &device)
            .require_grad(),
        features: t2(&data.features, c),
    };
    let bg = Tensor::<1>::from_data(TensorData::new(data.background.clone(), [c]), &device)
        .require_grad();
    let covars = t2(&data.covariances(), 6);
    let out = match shape {
        ShapeAs::QuatScale => render(&g, camera, bg.clone(), opts).unwrap(),
        ShapeAs::Covariance => {
            let gc = CovarianceGaussians {
                means: g.means.clone(),
                covars: covars.clone(),
                opacities: g.opacities.clone(),
                features: g.features.clone(),
            };
            render_covariances(&gc, camera, bg.clone(), opts).unwrap()
        }
    };
    let (h, w) = (camera.height as usize, camera.width as usize);
    let vf = Tensor::<3>::from_data(TensorData::new(weights(5, h * w * c), [h, w, c]), &device);
    let va = Tensor::<2>::from_data(TensorData::new(weights(6, h * w), [h, w]), &device);
    let mut loss = (out.features.clone() * vf).sum() + (out.alpha.clone() * va).sum();
    if let Some(d) = out.accumulated_depth.clone() {
        let vd = Tensor::<2>::from_data(TensorData::new(weights(7, h * w), [h, w]), &device);
        loss = loss + (d * vd).sum();
    }
    let grads = loss.backward();
    let g2 = |t: &Tensor<2>| flat(t.grad(&grads).expect("gradient reaches the input"));
    let g1 = |t: &Tensor<1>| flat(t.grad(&grads).expect("gradient reaches the input"));
    Run {
        depth: out.depth.clone().map(flat),
        radii: flat(out.radii.clone()),
        gid_from_isect: out
            .gid_from_isect
            .clone()
            .into_data()
            .convert::<i64>()
            .to_vec::<i64>()
            .unwrap(),
        grads: [
            vec![("means", g2(&g.means))],
            match shape {
                ShapeAs::QuatScale => vec![("quats", g2(&g.quats)), ("scales", g2(&g.scales))],
                ShapeAs::Covariance => vec![("covars", g2(&covars))],
            },
            vec![
                ("opacities", g1(&g.opacities)),
                ("features", g2(&g.features)),
                ("background", g1(&bg)),
                ("grad2d", g1(&out.grad2d_probe)),
            ],
        ]
        .concat(),
        features: flat(out.features),
        alpha: flat(out.alpha),
    }
}

/// Largest `|got − want|`, and that relative to the largest `|want|`.
fn errors(got: &[f32], want: &[f32]) -> (f32, f32) {
    assert_eq!(got.len(), want.len(), "lengths differ");
    let scale = want.iter().fold(0.0f32, |m, v| m.max(v.abs())).max(1e-12);
    let abs = got
        .iter()
        .zip(want)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    (abs, abs / scale)
}

fn assert_abs(name: &str, got: &[f32], want: &[f32], tol: f32) {
    let (abs, _) = errors(got, want);
    eprintln!("{name}: max |wgpu − cpu| = {abs:.2e}");
    assert!(
        abs <= tol,
        "{name}: max |wgpu − cpu| = {abs:.3e} > {tol:.0e}"
    );
}

fn assert_rel(name: &str, got: &[f32], want: &[f32], tol: f32) {
    let (abs, rel) = errors(got, want);
    eprintln!("{name}: max |wgpu − cpu| = {abs:.2e} ({rel:.2e} of max |cpu|)");
    assert!(
        rel <= tol,
        "{name}: max |wgpu − cpu| = {abs:.3e} is {rel:.3e} of max |cpu|, over {tol:.0e}"
    );
}

/// wgpu and CPU agree on `data` under `opts`.
fn check_parity(data: &SceneData, camera: &Camera, opts: RenderOptions) -> Option<usize> {
    check_parity_as(data, camera, opts, ShapeAs::QuatScale)
}

fn check_parity_as(
    data: &SceneData,
    camera: &Camera,
    opts: RenderOptions,
    shape: ShapeAs,
) -> Option<usize> {
    let gpu = wgpu_device()?;
    let cpu = run_as(&Device::ndarray(), data, camera, opts, shape);
    let gpu = run_as(&gpu, data, camera, opts, shape);
    assert_abs("features", &gpu.features, &cpu.features, 1e-4);
    assert_abs("alpha", &gpu.alpha, &cpu.alpha, 1e-4);
    if let (Some(g), Some(c)) = (&gpu.depth, &cpu.depth) {
        assert_rel("expected depth", g, c, 1e-4);
    }
    assert_eq!(gpu.radii, cpu.radii, "screen radii");
    assert!(
        !cpu.gid_from_isect.is_empty(),
        "the scene has intersections"
    );
    assert_eq!(
        gpu.gid_from_isect, cpu.gid_from_isect,
        "tile intersections in (tile, depth, index) order"
    );
    for ((name, g), (_, c)) in gpu.grads.iter().zip(&cpu.grads) {
        assert!(
            c.iter().any(|v| *v != 0.0),
            "{name}: the reference gradient is not all zero"
        );
        assert_rel(name, g, c, 1e-3);
    }
    Some(cpu.gid_from_isect.len())
}

// ---------------------------------------------------------------- parity

/// Classic mode, RGB, a 48×40 image (partial edge tiles, 3×3 tiles).
#[test]
fn wgpu_matches_cpu_classic_rgb() {
    let data = SceneData::random(11, 40, 3, 1.0, 0.05);
    check_parity(&data, &test_camera(48, 40), RenderOptions::default());
}

/// Covariance input (the same Gaussians as `[N, 6]` covariances), antialiased, with depth:
/// images, intersections and the covariance gradient agree with the CPU path.
#[test]
fn wgpu_matches_cpu_covariance_input() {
    let data = SceneData::random(13, 40, 3, 1.0, 0.05);
    let opts = RenderOptions {
        mode: RasterMode::Antialiased,
        depth: true,
        ..Default::default()
    };
    check_parity_as(&data, &test_camera(44, 36), opts, ShapeAs::Covariance);
}

/// Antialiased mode with the depth channel and four feature channels.
#[test]
fn wgpu_matches_cpu_antialiased_depth_c4() {
    let data = SceneData::random(12, 40, 4, 1.0, 0.05);
    let opts = RenderOptions {
        mode: RasterMode::Antialiased,
        depth: true,
        ..Default::default()
    };
    check_parity(&data, &test_camera(40, 33), opts);
}

/// Hundreds of large, nearly opaque Gaussians: several 256-wide shared-memory batches per tile,
/// pixels that saturate (T ≤ 1e-4, early exit), and α clamped at MAX_ALPHA.
#[test]
fn wgpu_matches_cpu_dense_opaque() {
    let data = SceneData::random(13, 700, 2, 2.0, 0.6);
    if let Some(m) = check_parity(&data, &test_camera(36, 28), RenderOptions::default()) {
        let tiles = 3 * 2;
        assert!(
            m > 256 * tiles,
            "{m} intersections: some tile needs several batches"
        );
    }
}

// ---------------------------------------------------------------- invariants on wgpu

/// No Gaussians: the image is the background, alpha is zero, and ∂L/∂bg = Σ_pixels v.
#[test]
fn wgpu_zero_gaussians_gives_background() {
    let Some(gpu) = wgpu_device() else { return };
    let data = SceneData::random(14, 0, 3, 1.0, 0.05);
    let camera = test_camera(20, 18);
    let out = run(&gpu, &data, &camera, RenderOptions::default());
    let (h, w, c) = (18, 20, 3);
    for (p, px) in out.features.chunks(c).enumerate() {
        assert_eq!(px, &data.background[..], "pixel {p} is the background");
    }
    assert!(out.alpha.iter().all(|&a| a == 0.0));
    assert!(out.gid_from_isect.is_empty());
    let v = weights(5, h * w * c);
    let want: Vec<f32> = (0..c)
        .map(|k| (0..h * w).map(|p| v[p * c + k]).sum())
        .collect();
    let bg = &out
        .grads
        .iter()
        .find(|(n, _)| *n == "background")
        .unwrap()
        .1;
    assert_rel("background grad", bg, &want, 1e-5);
}

/// Appending culled Gaussians (behind the camera, beyond `far`, NaN/Inf inputs, zero scale,
/// zero quaternion, opacity below 1/255, off-screen) leaves the wgpu image bit-identical, and
/// they get zero (finite) gradients.
#[test]
fn wgpu_culled_gaussians_change_nothing() {
    let Some(gpu) = wgpu_device() else { return };
    let camera = test_camera(32, 24);
    let opts = RenderOptions::default();
    let base = SceneData::random(15, 25, 3, 1.0, 0.05);
    let mut more = base.clone();
    let q = [1.0, 0.0, 0.0, 0.0];
    let s = [0.1; 3];
    let f = [0.5, 0.5, 0.5];
    more.push([0.0, 0.0, -5.0], q, s, 0.9, &f); // behind the camera
    more.push([0.0, 0.0, 200.0], q, s, 0.9, &f); // beyond far
    more.push([f32::NAN, 0.0, 0.0], q, s, 0.9, &f);
    more.push([0.0, 0.0, 0.0], [f32::INFINITY, 0.0, 0.0, 0.0], s, 0.9, &f);
    more.push([0.0, 0.0, 0.0], q, [0.1, 0.0, 0.1], 0.9, &f); // zero scale
    more.push([0.0, 0.0, 0.0], [0.0; 4], s, 0.9, &f); // zero quaternion
    more.push([0.0, 0.0, 0.0], q, s, 1e-3, &f); // below the alpha threshold
    more.push([0.0, 0.0, 0.0], q, s, 0.9, &[f32::NAN, 0.5, 0.5]);
    more.push([30.0, 0.0, 0.0], q, s, 0.9, &f); // off-screen
    let a = run(&gpu, &base, &camera, opts);
    let b = run(&gpu, &more, &camera, opts);
    assert_eq!(a.features, b.features, "image bit-identical");
    assert_eq!(a.alpha, b.alpha, "alpha bit-identical");
    assert_eq!(a.gid_from_isect, b.gid_from_isect);
    let n = base.len();
    for (name, g) in &b.grads {
        let per = g.len() / more.len();
        if *name == "background" {
            continue;
        }
        assert!(g.iter().all(|v| v.is_finite()), "{name}: finite");
        assert!(
            g[n * per..].iter().all(|&v| v == 0.0),
            "{name}: culled Gaussians get zero gradients"
        );
    }
}

// ---------------------------------------------------------------- timings

/// Forward and forward+backward times on wgpu against the CPU path, 2k and 20k Gaussians at
/// 256×192 (not a test of speed: run with `--ignored --nocapture` to print the figures).
#[test]
#[ignore]
fn wgpu_timings() {
    let Some(gpu) = wgpu_device() else { return };
    let camera = test_camera(256, 192);
    for n in [2_000usize, 20_000] {
        let data = SceneData::random(16, n, 3, 0.3, 0.05);
        for (name, device) in [("cpu (ndarray)", Device::ndarray()), ("wgpu", gpu.clone())] {
            let opts = RenderOptions::default();
            let forward = |d: &Device| run_forward(d, &data, &camera, opts).0;
            forward(&device); // warm-up (shader compilation)
            let reps = 3;
            let t = Instant::now();
            let mut isect = 0;
            for _ in 0..reps {
                isect = forward(&device);
            }
            let fwd = t.elapsed().as_secs_f64() / reps as f64;
            run(&device, &data, &camera, opts);
            let t = Instant::now();
            for _ in 0..reps {
                run(&device, &data, &camera, opts);
            }
            let both = t.elapsed().as_secs_f64() / reps as f64;
            eprintln!(
                "{name}: N = {n}, 256×192, {:.1} intersections per pixel (M·256/(H·W)): forward {:.1} ms, \
                 forward+backward {:.1} ms",
                isect as f64 * 256.0 / (256.0 * 192.0),
                fwd * 1e3,
                both * 1e3
            );
        }
    }
}

/// Forward only, synchronised by reading the image; returns the intersection count.
fn run_forward(
    device: &Device,
    data: &SceneData,
    camera: &Camera,
    opts: RenderOptions,
) -> (usize, Vec<f32>) {
    let n = data.len();
    let c = data.channels;
    let t2 =
        |v: &[f32], w: usize| Tensor::<2>::from_data(TensorData::new(v.to_vec(), [n, w]), device);
    let g = Gaussians {
        means: t2(&data.means, 3),
        quats: t2(&data.quats, 4),
        scales: t2(&data.scales, 3),
        opacities: Tensor::<1>::from_data(TensorData::new(data.opacities.clone(), [n]), device),
        features: t2(&data.features, c),
    };
    let bg = Tensor::<1>::from_data(TensorData::new(data.background.clone(), [c]), device);
    let out = render(&g, camera, bg, opts).unwrap();
    (out.num_intersections, flat(out.alpha))
}
