//! Tests of the Gaussian rasterizer (`pica::splat`): finite-difference gradients of every input
//! (f64 CPU path), the Burn autodiff op against the f64 analytic gradients, gsplat 1.5.3
//! reference fixtures (`scripts/make_splat_fixtures.py`), closed forms and invariants.
#![allow(deprecated)] // Device::ndarray

use burn::tensor::{Device, Tensor, TensorData};
use glam::{Mat3, Vec3};
use pica::capture::Camera;
use pica::splat::cpu::{self, CameraParams, Scene};
use pica::splat::{Gaussians, RasterMode, RenderOptions, render};

// ---------------------------------------------------------------- helpers

/// xorshift64* — a tiny deterministic generator so tests need no RNG crate API.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        ((self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64) / (1u64 << 53) as f64
    }
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next()
    }
    fn normal(&mut self) -> f64 {
        let (u, v) = (self.next().max(1e-300), self.next());
        (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
    }
}

/// Owned scene data (f64), convertible to the CPU path's [`Scene`] and to tensors.
#[derive(Clone, Debug)]
struct SceneData {
    means: Vec<f64>,
    quats: Vec<f64>,
    scales: Vec<f64>,
    opacities: Vec<f64>,
    features: Vec<f64>,
    background: Vec<f64>,
    channels: usize,
}

impl SceneData {
    fn random(seed: u64, n: usize, channels: usize, spread: f64) -> Self {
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
            s.means.extend([
                r.uniform(-1.0, 1.0) * spread,
                r.uniform(-0.8, 0.8) * spread,
                r.uniform(-0.8, 0.8),
            ]);
            let k = r.uniform(0.5, 2.0);
            s.quats.extend((0..4).map(|_| r.normal() * k));
            s.scales
                .extend((0..3).map(|_| r.uniform(0.03f64.ln(), 0.3f64.ln()).exp()));
            s.opacities.push(r.uniform(0.05, 0.95));
            s.features.extend((0..channels).map(|_| r.uniform(0.0, 1.0)));
        }
        s
    }

    fn len(&self) -> usize {
        self.opacities.len()
    }

    fn scene(&self) -> Scene<'_, f64> {
        Scene {
            means: &self.means,
            quats: &self.quats,
            scales: &self.scales,
            opacities: &self.opacities,
            features: &self.features,
            channels: self.channels,
            background: &self.background,
        }
    }

    fn gaussians(&self, device: &Device) -> Gaussians {
        let n = self.len();
        let t2 = |v: &[f64], w: usize| {
            let v: Vec<f32> = v.iter().map(|&x| x as f32).collect();
            Tensor::<2>::from_data(TensorData::new(v, [n, w]), device)
        };
        let op: Vec<f32> = self.opacities.iter().map(|&x| x as f32).collect();
        Gaussians {
            means: t2(&self.means, 3),
            quats: t2(&self.quats, 4),
            scales: t2(&self.scales, 3),
            opacities: Tensor::<1>::from_data(TensorData::new(op, [n]), device),
            features: t2(&self.features, self.channels),
        }
    }

    fn background(&self, device: &Device) -> Tensor<1> {
        let v: Vec<f32> = self.background.iter().map(|&x| x as f32).collect();
        Tensor::<1>::from_data(TensorData::new(v, [self.channels]), device)
    }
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

fn to_vec(t: Tensor<1>) -> Vec<f32> {
    t.into_data().convert::<f32>().to_vec::<f32>().unwrap()
}

fn flat<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    let n = t.shape().num_elements();
    to_vec(t.reshape([n]))
}

fn weights(seed: u64, len: usize) -> Vec<f64> {
    let mut r = Rng(seed | 1);
    (0..len).map(|_| r.normal()).collect()
}

/// `L = Σ rendered · v` with the f64 CPU path.
fn loss(scene: &Scene<'_, f64>, cam: &CameraParams<f64>, opts: RenderOptions, v: &[f64]) -> f64 {
    let fwd = cpu::forward(scene, cam, opts);
    fwd.rendered.iter().zip(v).map(|(a, b)| a * b).sum()
}

/// Largest |a − b| relative to `scale`.
fn max_rel_err(a: &[f64], b: &[f64], scale: f64) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs() / scale)
        .fold(0.0, f64::max)
}

fn max_abs(a: &[f64]) -> f64 {
    a.iter().fold(0.0f64, |m, v| m.max(v.abs()))
}

// ---------------------------------------------------------------- finite differences

/// Central differences (h = 1e-6, f64) of `L = Σ rendered·v` against the analytic backward for
/// every input lane. No smoothing of the cut-offs is needed: at this step no contribution
/// crosses the α = 1/255, T = 1e-4 or α-clamp thresholds in these scenes, which the test checks
/// by requiring agreement on every lane.
fn check_fd(seed: u64, mode: RasterMode, depth: bool, off_screen: bool) {
    let mut data = SceneData::random(seed, 9, 2, 1.0);
    let camera = test_camera(40, 34);
    let cam = CameraParams::<f64>::from_camera(&camera);
    if off_screen {
        // Two large Gaussians whose centres project beyond 1.3·tan(fov/2) (x/z ≈ ±0.8, y/z ≈ 0.75)
        // but whose extent reaches into the image: the clamped-Jacobian branch.
        for (k, (u, w)) in [(0.8, 0.1), (-0.1, 0.75)].into_iter().enumerate() {
            let world = camera.rotation.transpose()
                * (Vec3::new(u * 3.0, w * 3.0, 3.0) - camera.translation);
            data.means[3 * k..3 * k + 3].copy_from_slice(&[world.x as f64, world.y as f64, world.z as f64]);
            data.scales[3 * k..3 * k + 3].copy_from_slice(&[0.35, 0.3, 0.32]);
            data.opacities[k] = 0.9;
        }
    }
    let opts = RenderOptions { mode, depth };
    let fwd = cpu::forward(&data.scene(), &cam, opts);
    let v = weights(seed + 7, fwd.rendered.len());
    let grads = cpu::backward(&data.scene(), &cam, opts, fwd.view(), &v);
    assert!(
        fwd.bins.num_intersections() > 9,
        "scene should cover several tiles"
    );

    let h = 1e-6;
    let fields: [(&str, &Vec<f64>, fn(&mut SceneData) -> &mut Vec<f64>); 6] = [
        ("means", &grads.means, |s| &mut s.means),
        ("quats", &grads.quats, |s| &mut s.quats),
        ("scales", &grads.scales, |s| &mut s.scales),
        ("opacities", &grads.opacities, |s| &mut s.opacities),
        ("features", &grads.features, |s| &mut s.features),
        ("background", &grads.background, |s| &mut s.background),
    ];
    for (name, analytic, field) in fields {
        let mut numeric = vec![0.0; analytic.len()];
        for (i, out) in numeric.iter_mut().enumerate() {
            let mut plus = data.clone();
            field(&mut plus)[i] += h;
            let mut minus = data.clone();
            field(&mut minus)[i] -= h;
            *out = (loss(&plus.scene(), &cam, opts, &v) - loss(&minus.scene(), &cam, opts, &v))
                / (2.0 * h);
        }
        let scale = max_abs(&numeric).max(1e-3);
        let err = max_rel_err(analytic, &numeric, scale);
        assert!(
            max_abs(analytic) > 0.0,
            "{name}: gradient is identically zero"
        );
        assert!(
            err < 1e-5,
            "{name} ({mode:?}, depth {depth}): analytic {analytic:?} vs numeric {numeric:?}: \
             max error {err:.3e} of max |grad| {scale:.3e}"
        );
    }
}

#[test]
fn finite_differences_classic_every_input() {
    check_fd(1, RasterMode::Classic, false, false);
}

#[test]
fn finite_differences_antialiased_with_depth() {
    check_fd(2, RasterMode::Antialiased, true, false);
}

/// Gaussians well outside the view exercise the clamped-Jacobian branch.
#[test]
fn finite_differences_with_clamped_jacobian() {
    check_fd(3, RasterMode::Classic, true, true);
    check_fd(4, RasterMode::Antialiased, false, true);
}
