//! Tests of the Gaussian rasterizer (`pica::splat`): finite-difference gradients of every input
//! (f64 CPU path), the Burn autodiff op against the f64 analytic gradients, gsplat 1.5.3
//! reference fixtures (`scripts/make_splat_fixtures.py`), closed forms and invariants.
#![allow(deprecated)] // Device::ndarray

use crate::common;

use burn::tensor::{Device, Tensor, TensorData};
use glam::{Mat3, Vec3};
use pica::capture::Camera;
use pica::splat::cpu::{self, CameraParams, CpuSimd, Scene, Shape};
use pica::splat::{
    CovarianceGaussians, Gaussians, RasterMode, RenderOptions, render, render_covariances,
};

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
            s.features
                .extend((0..channels).map(|_| r.uniform(0.0, 1.0)));
        }
        s
    }

    fn len(&self) -> usize {
        self.opacities.len()
    }

    fn scene(&self) -> Scene<'_, f64> {
        Scene {
            means: &self.means,
            shape: Shape::QuatScale {
                quats: &self.quats,
                scales: &self.scales,
            },
            opacities: &self.opacities,
            features: &self.features,
            channels: self.channels,
            background: &self.background,
        }
    }

    fn gaussians(&self, device: &Device) -> Gaussians {
        let n = self.len();
        Gaussians {
            means: tensor(&self.means, [n, 3], device),
            quats: tensor(&self.quats, [n, 4], device),
            scales: tensor(&self.scales, [n, 3], device),
            opacities: tensor(&self.opacities, [n], device),
            features: tensor(&self.features, [n, self.channels], device),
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

/// Selects one input array of a scene (to perturb it).
type FieldAccess = fn(&mut SceneData) -> &mut Vec<f64>;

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
            data.means[3 * k..3 * k + 3].copy_from_slice(&[
                world.x as f64,
                world.y as f64,
                world.z as f64,
            ]);
            data.scales[3 * k..3 * k + 3].copy_from_slice(&[0.35, 0.3, 0.32]);
            data.opacities[k] = 0.9;
        }
    }
    let opts = RenderOptions {
        mode,
        depth,
        ..Default::default()
    };
    let fwd = cpu::forward(&data.scene(), &cam, opts);
    let v = weights(seed + 7, fwd.rendered.len());
    let grads = cpu::backward(&data.scene(), &cam, opts, fwd.view(), &v);
    assert!(
        fwd.bins.num_intersections() > 9,
        "scene should cover several tiles"
    );

    let h = 1e-6;
    let fields: [(&str, &Vec<f64>, FieldAccess); 6] = [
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

// ---------------------------------------------------------------- the Burn op (f32, autodiff)

fn autodiff_device() -> Device {
    Device::ndarray().autodiff()
}

/// Input gradients of `L = Σ features·v_f + Σ accumulated_depth·v_d + Σ alpha·v_a` through
/// `splat::render` (or `render_covariances`) on the autodiff ndarray device.
struct OpGrads {
    means: Vec<f32>,
    /// The shape input's gradients, named: `quats` and `scales`, `covars`, or `rotations` and
    /// `scales`.
    shape: Vec<(&'static str, Vec<f32>)>,
    opacities: Vec<f32>,
    features: Vec<f32>,
    background: Vec<f32>,
    probe: Vec<f32>,
    rendered: Vec<f32>,
    alpha: Vec<f32>,
    visible: Vec<bool>,
}

/// How a scene's Gaussian shapes reach the op (for fixtures: `shape` in the generator).
enum SceneShape {
    /// `render`: the scene's own quaternions and scales.
    QuatScale,
    /// `render_covariances`: upper triangles `[N, 6]`.
    Covariance(Vec<f64>),
    /// `CovarianceGaussians::from_rotations`: rotation matrices `[N, 3, 3]` and the scene's
    /// scales.
    Rotation(Vec<f64>),
}

/// A shape-input leaf tensor whose gradient is read back.
enum Leaf {
    D2(Tensor<2>),
    D3(Tensor<3>),
}

fn tensor<const D: usize>(v: &[f64], dims: [usize; D], device: &Device) -> Tensor<D> {
    let v: Vec<f32> = v.iter().map(|&x| x as f32).collect();
    Tensor::<D>::from_data(TensorData::new(v, dims), device)
}

/// `v` is `[H, W, C (+1 depth)]` and `v_alpha` is `[H, W]`.
fn op_grads(
    data: &SceneData,
    camera: &Camera,
    opts: RenderOptions,
    v: &[f32],
    v_alpha: &[f32],
) -> OpGrads {
    op_grads_with(data, &SceneShape::QuatScale, camera, opts, v, v_alpha)
}

fn op_grads_with(
    data: &SceneData,
    shape: &SceneShape,
    camera: &Camera,
    opts: RenderOptions,
    v: &[f32],
    v_alpha: &[f32],
) -> OpGrads {
    let device = autodiff_device();
    let n = data.len();
    let means = tensor(&data.means, [n, 3], &device).require_grad();
    let opacities = tensor(&data.opacities, [n], &device).require_grad();
    let features = tensor(&data.features, [n, data.channels], &device).require_grad();
    let bg = data.background(&device).require_grad();
    let (out, leaves) = match shape {
        SceneShape::QuatScale => {
            let quats = tensor(&data.quats, [n, 4], &device).require_grad();
            let scales = tensor(&data.scales, [n, 3], &device).require_grad();
            let g = Gaussians {
                means: means.clone(),
                quats: quats.clone(),
                scales: scales.clone(),
                opacities: opacities.clone(),
                features: features.clone(),
            };
            let out = render(&g, camera, bg.clone(), opts).unwrap();
            (
                out,
                vec![("quats", Leaf::D2(quats)), ("scales", Leaf::D2(scales))],
            )
        }
        SceneShape::Covariance(covars) => {
            let covars = tensor(covars, [n, 6], &device).require_grad();
            let g = CovarianceGaussians {
                means: means.clone(),
                covars: covars.clone(),
                opacities: opacities.clone(),
                features: features.clone(),
            };
            let out = render_covariances(&g, camera, bg.clone(), opts).unwrap();
            (out, vec![("covars", Leaf::D2(covars))])
        }
        SceneShape::Rotation(rotations) => {
            let rot = tensor(rotations, [n, 3, 3], &device).require_grad();
            let scales = tensor(&data.scales, [n, 3], &device).require_grad();
            let g = CovarianceGaussians::from_rotations(
                means.clone(),
                rot.clone(),
                scales.clone(),
                opacities.clone(),
                features.clone(),
            )
            .unwrap();
            let out = render_covariances(&g, camera, bg.clone(), opts).unwrap();
            (
                out,
                vec![("rotations", Leaf::D3(rot)), ("scales", Leaf::D2(scales))],
            )
        }
    };
    let (h, w, c) = (camera.height as usize, camera.width as usize, data.channels);
    let ch = c + usize::from(opts.depth);
    let vt = Tensor::<3>::from_data(TensorData::new(v.to_vec(), [h, w, ch]), &device);
    let va = Tensor::<2>::from_data(TensorData::new(v_alpha.to_vec(), [h, w]), &device);
    let mut loss = (out.features.clone() * vt.clone().slice([0..h, 0..w, 0..c])).sum()
        + (out.alpha.clone() * va).sum();
    if let Some(d) = out.accumulated_depth.clone() {
        loss = loss + (d * vt.slice([0..h, 0..w, c..c + 1]).reshape([h, w])).sum();
    }
    let grads = loss.backward();
    let gr = |t: &Tensor<2>| flat(t.grad(&grads).expect("gradient reaches the input"));
    let g1 = |t: &Tensor<1>| to_vec(t.grad(&grads).expect("gradient reaches the input"));
    OpGrads {
        means: gr(&means),
        shape: leaves
            .iter()
            .map(|(name, leaf)| {
                let g = match leaf {
                    Leaf::D2(t) => gr(t),
                    Leaf::D3(t) => flat3(t.grad(&grads).expect("gradient reaches the input")),
                };
                (*name, g)
            })
            .collect(),
        opacities: g1(&opacities),
        features: gr(&features),
        background: g1(&bg),
        probe: g1(&out.grad2d_probe),
        visible: out.visible.into_data().to_vec::<bool>().unwrap(),
        rendered: flat(out.features),
        alpha: flat(out.alpha),
    }
}

fn assert_close(name: &str, got: &[f32], want: &[f64], rel: f64) {
    assert_eq!(got.len(), want.len(), "{name}: length");
    let scale = max_abs(want).max(1e-6);
    let got64: Vec<f64> = got.iter().map(|&v| v as f64).collect();
    let err = max_rel_err(&got64, want, scale);
    eprintln!("{name}: max error {err:.2e} (relative to max |ref| {scale:.2e})");
    assert!(
        err <= rel,
        "{name}: max error {err:.3e} relative to max |ref| {scale:.3e} exceeds {rel:.0e}"
    );
}

/// The autodiff op (f32) gives the same gradients as the f64 CPU path, for every input and for
/// the screen-space statistic, so `loss.backward()` reaches all of them.
#[test]
fn autodiff_op_matches_f64_backward() {
    let data = SceneData::random(11, 30, 3, 1.0);
    let camera = test_camera(48, 40);
    for opts in [
        RenderOptions {
            mode: RasterMode::Classic,
            depth: true,
            ..Default::default()
        },
        RenderOptions {
            mode: RasterMode::Antialiased,
            depth: false,
            ..Default::default()
        },
    ] {
        let cam = CameraParams::<f64>::from_camera(&camera);
        let fwd = cpu::forward(&data.scene(), &cam, opts);
        let (h, w, c) = (40, 48, 3);
        let ch = c + usize::from(opts.depth);
        let v: Vec<f32> = weights(5, h * w * ch).iter().map(|&x| x as f32).collect();
        let va: Vec<f32> = weights(6, h * w).iter().map(|&x| x as f32).collect();
        let layout = cpu::OutputLayout::new(h * w, c, ch);
        let mut v_full = vec![0.0f64; layout.len()];
        for p in 0..h * w {
            for k in 0..ch {
                v_full[layout.channel(p, k)] = v[p * ch + k] as f64;
            }
            v_full[layout.alpha(p)] = va[p] as f64;
        }
        let want = cpu::backward(&data.scene(), &cam, opts, fwd.view(), &v_full);
        let got = op_grads(&data, &camera, opts, &v, &va);
        let rendered_ref: Vec<f64> = (0..h * w)
            .flat_map(|p| (0..c).map(move |k| layout.channel(p, k)))
            .map(|i| fwd.rendered[i])
            .collect();
        assert_close("image", &got.rendered, &rendered_ref, 1e-5);
        assert_close("means", &got.means, &want.means, 1e-4);
        let [("quats", quats), ("scales", scales)] = &got.shape[..] else {
            panic!("quaternion-path gradients: {:?}", got.shape.len())
        };
        assert_close("quats", quats, &want.quats, 1e-4);
        assert_close("scales", scales, &want.scales, 1e-4);
        assert_close("opacities", &got.opacities, &want.opacities, 1e-4);
        assert_close("features", &got.features, &want.features, 1e-4);
        assert_close("background", &got.background, &want.background, 1e-4);
        assert_close("grad2d", &got.probe, &want.mean2d_norm, 1e-4);
        assert!(max_abs(&want.mean2d_norm) > 0.0);
    }
}

// ---------------------------------------------------------------- gsplat 1.5.3 fixtures

struct Fixture {
    /// Means, opacities, features, background, and the scales (and quaternions) where the
    /// shape input has them (empty otherwise).
    data: SceneData,
    shape: SceneShape,
    camera: Camera,
    opts: RenderOptions,
    render: Vec<f64>,
    alpha: Vec<f64>,
    v_render: Vec<f32>,
    v_alpha: Vec<f32>,
    /// gsplat's gradients of means, opacities, features and background.
    grads: [Vec<f64>; 4],
    /// gsplat's gradients of the shape input, named as in [`OpGrads::shape`].
    shape_grads: Vec<(&'static str, Vec<f64>)>,
    visible: Vec<i64>,
}

fn read_f64(z: &mut pica::io::npz::NpzArchive, name: &str) -> Vec<f64> {
    z.f32(name).unwrap().iter().map(|&v| v as f64).collect()
}

fn load_fixture(name: &str) -> Fixture {
    let path = format!(
        "{}/tests/fixtures/splat/{name}.npz",
        env!("CARGO_MANIFEST_DIR")
    );
    let mut z = pica::io::npz::NpzArchive::open(&path).unwrap();
    // Inputs are stored in f64; reading through f32 is what the op consumes anyway.
    let mut f = |k: &str| read_f64(&mut z, k);
    let means = f("means");
    let opacities = f("opacities");
    let features = f("features");
    let background = f("background");
    let rot = f("rotation");
    let t = f("translation");
    let k = f("intrinsics");
    let clip = f("clip");
    let render = f("render");
    let alpha = f("alpha");
    let v_render: Vec<f32> = f("v_render").iter().map(|&v| v as f32).collect();
    let v_alpha: Vec<f32> = f("v_alpha").iter().map(|&v| v as f32).collect();
    let grads = [
        f("grad_means"),
        f("grad_opacities"),
        f("grad_features"),
        f("grad_background"),
    ];
    let (shape, quats, scales, shape_grads) = if z.has("covars") {
        let grads = vec![("covars", read_f64(&mut z, "grad_covars"))];
        (
            SceneShape::Covariance(read_f64(&mut z, "covars")),
            vec![],
            vec![],
            grads,
        )
    } else {
        let rotations = z.has("rotations");
        let mut f = |k: &str| read_f64(&mut z, k);
        let grad_scales = ("scales", f("grad_scales"));
        if rotations {
            let grads = vec![("rotations", f("grad_rotations")), grad_scales];
            (
                SceneShape::Rotation(f("rotations")),
                vec![],
                f("scales"),
                grads,
            )
        } else {
            let grads = vec![("quats", f("grad_quats")), grad_scales];
            (SceneShape::QuatScale, f("quats"), f("scales"), grads)
        }
    };
    let size: Vec<i64> = z.i64("size").unwrap().iter().copied().collect();
    let aa = z
        .i64("antialiased")
        .unwrap()
        .iter()
        .copied()
        .next()
        .unwrap()
        == 1;
    let depth = z.i64("depth").unwrap().iter().copied().next().unwrap() == 1;
    let visible: Vec<i64> = z.i64("visible").unwrap().iter().copied().collect();
    let channels = background.len();
    let r = |i: usize, j: usize| rot[3 * i + j] as f32;
    let camera = Camera {
        rotation: Mat3::from_cols(
            Vec3::new(r(0, 0), r(1, 0), r(2, 0)),
            Vec3::new(r(0, 1), r(1, 1), r(2, 1)),
            Vec3::new(r(0, 2), r(1, 2), r(2, 2)),
        ),
        translation: Vec3::new(t[0] as f32, t[1] as f32, t[2] as f32),
        fx: k[0] as f32,
        fy: k[1] as f32,
        cx: k[2] as f32,
        cy: k[3] as f32,
        width: size[0] as u32,
        height: size[1] as u32,
        near: clip[0] as f32,
        far: clip[1] as f32,
    };
    camera.validate().unwrap();
    Fixture {
        data: SceneData {
            means,
            quats,
            scales,
            opacities,
            features,
            background,
            channels,
        },
        shape,
        camera,
        opts: RenderOptions {
            mode: if aa {
                RasterMode::Antialiased
            } else {
                RasterMode::Classic
            },
            depth,
            ..Default::default()
        },
        render,
        alpha,
        v_render,
        v_alpha,
        grads,
        shape_grads,
        visible,
    }
}

/// Checks the op against fixture `name`, with the CPU rasterizer's SIMD lane groups (where this
/// CPU has them) and with the scalar path.
fn check_fixture(name: &str) {
    let fx = load_fixture(name);
    for simd in [CpuSimd::Auto, CpuSimd::Off] {
        check_fixture_with(
            &format!("{name} ({simd:?})"),
            &fx,
            RenderOptions { simd, ..fx.opts },
        );
    }
}

fn check_fixture_with(name: &str, fx: &Fixture, opts: RenderOptions) {
    let got = op_grads_with(
        &fx.data,
        &fx.shape,
        &fx.camera,
        opts,
        &fx.v_render,
        &fx.v_alpha,
    );
    let (h, w) = (fx.camera.height as usize, fx.camera.width as usize);
    let c = fx.data.channels;
    let ch = c + usize::from(opts.depth);
    let features_ref: Vec<f64> = (0..h * w)
        .flat_map(|p| (0..c).map(move |k| p * ch + k))
        .map(|i| fx.render[i])
        .collect();
    // Images: absolute error ≤ 1e-4 per pixel.
    for (what, got, want) in [
        ("image", &got.rendered, &features_ref),
        ("alpha", &got.alpha, &fx.alpha),
    ] {
        let err = got
            .iter()
            .zip(want.iter())
            .map(|(a, b)| (*a as f64 - b).abs())
            .fold(0.0, f64::max);
        eprintln!("{name} {what}: max abs error {err:.2e}");
        assert!(err <= 1e-4, "{name} {what}: max abs error {err:.3e} > 1e-4");
    }
    // Gradients: within 1e-3 of the largest reference magnitude of each array.
    let common = [
        ("means", &got.means, &fx.grads[0]),
        ("opacities", &got.opacities, &fx.grads[1]),
        ("features", &got.features, &fx.grads[2]),
        ("background", &got.background, &fx.grads[3]),
    ];
    assert_eq!(got.shape.len(), fx.shape_grads.len());
    let shape = got
        .shape
        .iter()
        .zip(&fx.shape_grads)
        .map(|((n, g), (m, want))| {
            assert_eq!(n, m, "{name}: shape gradients in the same order");
            (*n, g, want)
        });
    for (n, g, want) in common.into_iter().chain(shape) {
        assert!(
            max_abs(want) > 0.0,
            "{name}: reference grad {n} is all zero"
        );
        assert_close(&format!("{name} grad {n}"), g, want, 1e-3);
    }
    // Culling: the opacity-aware extent keeps a subset of what gsplat's 3.33σ torch reference
    // keeps, and what it drops contributes nothing (zero reference gradient).
    assert_eq!(fx.visible.len(), fx.data.len());
    for (i, (&ours, &theirs)) in got.visible.iter().zip(&fx.visible).enumerate() {
        assert!(
            !ours || theirs == 1,
            "{name}: Gaussian {i} visible here but culled by gsplat"
        );
        if theirs == 0 {
            assert_eq!(
                fx.grads[1][i], 0.0,
                "{name}: gsplat-culled Gaussian {i} has a gradient"
            );
        }
    }
}

#[test]
fn gsplat_fixture_classic_rgb() {
    check_fixture("classic_rgb");
}

#[test]
fn gsplat_fixture_antialiased_c4_depth() {
    check_fixture("antialiased_c4_depth");
}

#[test]
fn gsplat_fixture_dense_opaque() {
    check_fixture("dense_opaque");
}

#[test]
fn gsplat_fixture_wide_c1() {
    check_fixture("wide_c1");
}

/// Covariance `[N, 6]` input against gsplat's projection of the same covariances, with
/// gradients with respect to the six upper-triangle numbers.
#[test]
fn gsplat_fixture_covariance_rgb() {
    check_fixture("covariance_rgb");
}

/// Rotation-matrix input (`CovarianceGaussians::from_rotations`), antialiased, with gradients
/// with respect to the matrices' nine entries and the scales.
#[test]
fn gsplat_fixture_rotation_aa_c2() {
    check_fixture("rotation_aa_c2");
}

// ---------------------------------------------------------------- closed forms and invariants

/// Forward + backward on the f32 CPU path: (rendered, gradients).
fn run_f32(d: &SceneData, camera: &Camera, opts: RenderOptions) -> (Vec<f32>, cpu::Gradients<f32>) {
    let c = |v: &[f64]| v.iter().map(|&x| x as f32).collect::<Vec<f32>>();
    let (m, q, s, o, f, b) = (
        c(&d.means),
        c(&d.quats),
        c(&d.scales),
        c(&d.opacities),
        c(&d.features),
        c(&d.background),
    );
    let scene = Scene {
        means: &m,
        shape: Shape::QuatScale {
            quats: &q,
            scales: &s,
        },
        opacities: &o,
        features: &f,
        channels: d.channels,
        background: &b,
    };
    scene.check().unwrap();
    let cam = CameraParams::<f32>::from_camera(camera);
    let fwd = cpu::forward(&scene, &cam, opts);
    let v: Vec<f32> = weights(99, fwd.rendered.len())
        .iter()
        .map(|&x| x as f32)
        .collect();
    let g = cpu::backward(&scene, &cam, opts, fwd.view(), &v);
    (fwd.rendered, g)
}

fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

/// One isotropic Gaussian on the optical axis of an identity camera: the image is
/// `α·f + (1 − α)·bg` with `α = min(0.999, o·exp(−½(dx²/Σxx + dy²/Σyy)))`, `Σxx = (fx·s/d)² + 0.3`,
/// cut at α < 1/255 — computed here independently of the rasterizer.
#[test]
fn single_gaussian_matches_closed_form() {
    let (w, h) = (37u32, 29u32);
    let camera = Camera {
        rotation: Mat3::IDENTITY,
        translation: Vec3::ZERO,
        fx: 30.0,
        fy: 26.0,
        cx: 18.2,
        cy: 14.6,
        width: w,
        height: h,
        near: 0.01,
        far: 100.0,
    };
    let (d, s, o) = (2.0f64, 0.2f64, 0.8f64);
    let data = SceneData {
        means: vec![0.0, 0.0, d],
        quats: vec![0.3, 0.0, 0.0, 0.0], // identity rotation, not unit
        scales: vec![s, s, s],
        opacities: vec![o],
        features: vec![0.9, 0.2],
        background: vec![0.1, 0.6],
        channels: 2,
    };
    let opts = RenderOptions {
        mode: RasterMode::Classic,
        depth: true,
        ..Default::default()
    };
    let (img, _) = run_f32(&data, &camera, opts);
    let sxx = (30.0 * s / d).powi(2) + 0.3;
    let syy = (26.0 * s / d).powi(2) + 0.3;
    let layout = cpu::OutputLayout::new((w * h) as usize, 2, 3);
    for y in 0..h as usize {
        for x in 0..w as usize {
            let dx = 18.2f32 as f64 - (x as f64 + 0.5);
            let dy = 14.6f32 as f64 - (y as f64 + 0.5);
            let mut a = (o * (-0.5 * (dx * dx / sxx + dy * dy / syy)).exp()).min(0.999);
            if a < 1.0 / 255.0 {
                a = 0.0;
            }
            let p = y * w as usize + x;
            let lanes = [
                layout.channel(p, 0),
                layout.channel(p, 1),
                layout.channel(p, 2),
                layout.alpha(p),
            ];
            let want = [
                0.9 * a + 0.1 * (1.0 - a),
                0.2 * a + 0.6 * (1.0 - a),
                a * d,
                a,
            ];
            for (k, (&i, want)) in lanes.iter().zip(want).enumerate() {
                assert!(
                    (img[i] as f64 - want).abs() < 2e-6,
                    "pixel ({x},{y}) lane {k}: {} vs {want}",
                    img[i],
                );
            }
        }
    }
}

/// The front Gaussian wins whatever the input order, and expected depth is the
/// weight-normalised mean of the two depths.
#[test]
fn expected_depth_and_depth_order() {
    let device = Device::ndarray();
    let camera = test_camera(32, 32);
    let centre = camera.rotation.transpose() * (Vec3::new(0.0, 0.0, 3.0) - camera.translation);
    let behind = camera.rotation.transpose() * (Vec3::new(0.0, 0.0, 4.0) - camera.translation);
    let make = |order: [usize; 2]| {
        let pts = [centre, behind];
        let cols = [[1.0, 0.0], [0.0, 1.0]];
        let mut d = SceneData {
            means: vec![],
            quats: vec![],
            scales: vec![],
            opacities: vec![],
            features: vec![],
            background: vec![0.0, 0.0],
            channels: 2,
        };
        for &i in &order {
            d.means
                .extend([pts[i].x as f64, pts[i].y as f64, pts[i].z as f64]);
            d.quats.extend([1.0, 0.0, 0.0, 0.0]);
            d.scales.extend([0.5, 0.5, 0.5]);
            d.opacities.push(0.999);
            d.features.extend(cols[i]);
        }
        d
    };
    for order in [[0, 1], [1, 0]] {
        let d = make(order);
        let out = render(
            &d.gaussians(&device),
            &camera,
            d.background(&device),
            RenderOptions {
                mode: RasterMode::Classic,
                depth: true,
                ..Default::default()
            },
        )
        .unwrap();
        let feats = flat(out.features);
        let depth = flat(out.depth.unwrap());
        let centre_px = (16 * 32 + 16) as usize;
        assert!(
            feats[2 * centre_px] > 0.95,
            "front (red) Gaussian wins: {}",
            feats[2 * centre_px]
        );
        assert!(feats[2 * centre_px + 1] < 0.05, "back (green) hidden");
        // With black background, red = w_front and green = w_back, so ED = (3·red + 4·green)/(red + green).
        for (px, &ed) in depth.iter().enumerate() {
            let (r, g) = (feats[2 * px], feats[2 * px + 1]);
            if r + g > 0.01 {
                let want = (3.0 * r + 4.0 * g) / (r + g);
                assert!(
                    (ed - want).abs() < 1e-4,
                    "pixel {px}: expected depth {ed} vs {want}"
                );
            }
        }
    }
}

/// Zero Gaussians: the image is the background, alpha 0, and ∂L/∂background = Σ_pixels v.
#[test]
fn zero_gaussians_give_background() {
    let device = autodiff_device();
    let camera = test_camera(20, 18);
    let g = Gaussians {
        means: Tensor::<2>::zeros([0, 3], &device),
        quats: Tensor::<2>::zeros([0, 4], &device),
        scales: Tensor::<2>::zeros([0, 3], &device),
        opacities: Tensor::<1>::zeros([0], &device),
        features: Tensor::<2>::zeros([0, 3], &device),
    };
    let bg = Tensor::<1>::from_data(TensorData::new(vec![0.25f32, 0.5, 0.75], [3]), &device)
        .require_grad();
    let out = render(&g, &camera, bg.clone(), RenderOptions::default()).unwrap();
    assert_eq!(out.num_intersections, 0);
    let img = flat(out.features.clone());
    for px in img.chunks(3) {
        assert_eq!(px, [0.25, 0.5, 0.75]);
    }
    assert!(flat(out.alpha.clone()).iter().all(|&a| a == 0.0));
    let grads = (out.features * 2.0).sum().backward();
    let gb = to_vec(bg.grad(&grads).unwrap());
    assert_eq!(gb, vec![2.0 * 20.0 * 18.0; 3]);
}

/// Gaussians that must be culled: non-finite values anywhere, zero or negative scales, a zero
/// quaternion, zero opacity, behind the camera, beyond the far plane, far off screen.
/// One appended Gaussian: mean, quaternion, scales, opacity, value of every feature channel.
type CulledCase = ([f64; 3], [f64; 4], [f64; 3], f64, f64);

fn append_culled(d: &SceneData, camera: &Camera) -> SceneData {
    let mut out = d.clone();
    let front = camera.rotation.transpose() * (Vec3::new(0.0, 0.0, 3.0) - camera.translation);
    let good_mean = [front.x as f64, front.y as f64, front.z as f64];
    let behind = camera.rotation.transpose() * (Vec3::new(0.0, 0.0, -3.0) - camera.translation);
    let far = camera.rotation.transpose() * (Vec3::new(0.0, 0.0, 500.0) - camera.translation);
    let off = camera.rotation.transpose() * (Vec3::new(300.0, 0.0, 3.0) - camera.translation);
    let v = |p: Vec3| [p.x as f64, p.y as f64, p.z as f64];
    let nan = f64::NAN;
    let inf = f64::INFINITY;
    let cases: Vec<CulledCase> = vec![
        ([nan, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0], [0.1; 3], 0.5, 0.5),
        (good_mean, [1.0, 0.0, 0.0, 0.0], [inf, 0.1, 0.1], 0.5, 0.5),
        (good_mean, [1.0, 0.0, 0.0, 0.0], [0.0, 0.1, 0.1], 0.5, 0.5),
        (good_mean, [1.0, 0.0, 0.0, 0.0], [-0.1, 0.1, 0.1], 0.5, 0.5),
        (good_mean, [0.0, 0.0, 0.0, 0.0], [0.1; 3], 0.5, 0.5),
        (good_mean, [nan, 0.0, 0.0, 1.0], [0.1; 3], 0.5, 0.5),
        (good_mean, [1.0, 0.0, 0.0, 0.0], [0.1; 3], 0.0, 0.5),
        (good_mean, [1.0, 0.0, 0.0, 0.0], [0.1; 3], nan, 0.5),
        (good_mean, [1.0, 0.0, 0.0, 0.0], [0.1; 3], 0.5, nan),
        (good_mean, [1.0, 0.0, 0.0, 0.0], [0.1; 3], 0.5, inf),
        (v(behind), [1.0, 0.0, 0.0, 0.0], [0.1; 3], 0.9, 0.5),
        (v(far), [1.0, 0.0, 0.0, 0.0], [0.1; 3], 0.9, 0.5),
        (v(off), [1.0, 0.0, 0.0, 0.0], [0.1; 3], 0.9, 0.5),
        ([inf, inf, inf], [1.0, 0.0, 0.0, 0.0], [0.1; 3], 0.9, 0.5),
    ];
    for (m, q, s, o, f) in cases {
        out.means.extend(m);
        out.quats.extend(q);
        out.scales.extend(s);
        out.opacities.push(o);
        out.features.extend(std::iter::repeat_n(f, d.channels));
    }
    out
}

#[test]
fn appending_culled_gaussians_is_bit_identical() {
    let camera = test_camera(40, 34);
    let base = SceneData::random(21, 25, 3, 1.0);
    let more = append_culled(&base, &camera);
    let n = base.len();
    for opts in [
        RenderOptions {
            mode: RasterMode::Classic,
            depth: true,
            ..Default::default()
        },
        RenderOptions {
            mode: RasterMode::Antialiased,
            depth: false,
            ..Default::default()
        },
    ] {
        let (img_a, ga) = run_f32(&base, &camera, opts);
        let (img_b, gb) = run_f32(&more, &camera, opts);
        assert!(img_b.iter().all(|v| v.is_finite()), "no NaN image");
        assert_eq!(
            bits(&img_a),
            bits(&img_b),
            "image changed by culled Gaussians"
        );
        assert_eq!(bits(&ga.means), bits(&gb.means[..3 * n]));
        assert_eq!(bits(&ga.quats), bits(&gb.quats[..4 * n]));
        assert_eq!(bits(&ga.scales), bits(&gb.scales[..3 * n]));
        assert_eq!(bits(&ga.opacities), bits(&gb.opacities[..n]));
        assert_eq!(bits(&ga.features), bits(&gb.features[..3 * n]));
        assert_eq!(bits(&ga.background), bits(&gb.background));
        for g in [
            &gb.means[3 * n..],
            &gb.quats[4 * n..],
            &gb.scales[3 * n..],
            &gb.opacities[n..],
        ] {
            assert!(
                g.iter().all(|&v| v == 0.0),
                "culled Gaussians get zero gradients"
            );
        }
    }
    // Through the Burn op as well: visible flags are false for all the appended ones.
    let device = Device::ndarray();
    let out = render(
        &more.gaussians(&device),
        &camera,
        more.background(&device),
        RenderOptions::default(),
    )
    .unwrap();
    let vis = out.visible.into_data().to_vec::<bool>().unwrap();
    assert!(vis[n..].iter().all(|&v| !v));
    assert!(vis[..n].iter().filter(|&&v| v).count() > n / 2);
    assert!(flat(out.features).iter().all(|v| v.is_finite()));
}

/// The same scene with the Gaussians listed in another order renders bit-identically, and every
/// Gaussian's gradient is bit-identical (order is by depth, reductions follow tile order).
#[test]
fn permuting_gaussians_is_bit_identical() {
    let camera = test_camera(40, 34);
    let d = SceneData::random(31, 40, 2, 1.0);
    let n = d.len();
    let perm: Vec<usize> = (0..n).map(|i| (i * 17 + 5) % n).collect();
    let mut p = d.clone();
    for (dst, &src) in perm.iter().enumerate() {
        p.means[3 * dst..3 * dst + 3].copy_from_slice(&d.means[3 * src..3 * src + 3]);
        p.quats[4 * dst..4 * dst + 4].copy_from_slice(&d.quats[4 * src..4 * src + 4]);
        p.scales[3 * dst..3 * dst + 3].copy_from_slice(&d.scales[3 * src..3 * src + 3]);
        p.opacities[dst] = d.opacities[src];
        p.features[2 * dst..2 * dst + 2].copy_from_slice(&d.features[2 * src..2 * src + 2]);
    }
    let opts = RenderOptions {
        mode: RasterMode::Classic,
        depth: true,
        ..Default::default()
    };
    let (img_a, ga) = run_f32(&d, &camera, opts);
    let (img_b, gb) = run_f32(&p, &camera, opts);
    assert_eq!(bits(&img_a), bits(&img_b));
    for (dst, &src) in perm.iter().enumerate() {
        assert_eq!(
            bits(&ga.means[3 * src..3 * src + 3]),
            bits(&gb.means[3 * dst..3 * dst + 3])
        );
        assert_eq!(ga.opacities[src].to_bits(), gb.opacities[dst].to_bits());
        assert_eq!(ga.mean2d_norm[src].to_bits(), gb.mean2d_norm[dst].to_bits());
    }
}

/// Forward and backward are bit-identical across runs and rayon thread counts.
#[test]
fn deterministic_across_runs_and_thread_counts() {
    let camera = test_camera(64, 48);
    let d = SceneData::random(41, 300, 3, 1.0);
    let opts = RenderOptions {
        mode: RasterMode::Antialiased,
        depth: true,
        ..Default::default()
    };
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| run_f32(&d, &camera, opts))
    };
    let (img1, g1) = run(1);
    for threads in [1, 2, 3, 8] {
        let (img, g) = run(threads);
        assert_eq!(bits(&img1), bits(&img), "{threads} threads: image");
        for (a, b) in [
            (&g1.means, &g.means),
            (&g1.quats, &g.quats),
            (&g1.scales, &g.scales),
            (&g1.opacities, &g.opacities),
            (&g1.features, &g.features),
            (&g1.background, &g.background),
            (&g1.mean2d_norm, &g.mean2d_norm),
        ] {
            assert_eq!(bits(a), bits(b), "{threads} threads: gradients");
        }
    }
}

/// The SIMD lane groups (8-wide AVX2 where this CPU has it) and the scalar path give the same
/// image and gradients up to float rounding — they differ only in `exp` (≤ 3e-7 relative) and
/// in the summation order of each record's per-pixel gradient terms. Odd image sizes put
/// partial tiles and partial lane groups at the right and bottom edges; the dense scene makes
/// pixels saturate (the T ≤ 1e-4 stop).
#[test]
fn simd_lane_groups_match_the_scalar_path() {
    for (seed, n, w, h, spread, mode) in [
        (61, 300, 61, 37, 1.0, RasterMode::Classic),
        (62, 600, 45, 50, 0.6, RasterMode::Antialiased),
    ] {
        let camera = test_camera(w, h);
        let mut d = SceneData::random(seed, n, 3, spread);
        for o in &mut d.opacities {
            *o = o.max(0.5);
        }
        let opts = |simd| RenderOptions {
            mode,
            depth: true,
            simd,
        };
        let (img_s, gs) = run_f32(&d, &camera, opts(CpuSimd::Off));
        let (img_v, gv) = run_f32(&d, &camera, opts(CpuSimd::Auto));
        let alpha = &img_s[img_s.len() - (w * h) as usize..];
        let dense = alpha.iter().filter(|&&a| a > 0.999).count();
        eprintln!(
            "seed {seed}: {dense} pixels with alpha > 0.999, max {}",
            alpha.iter().fold(0f32, |m, &a| m.max(a))
        );
        assert!(
            dense > 0,
            "seed {seed}: no pixel deep enough for the T ≤ 1e-4 stop"
        );
        let err = img_s
            .iter()
            .zip(&img_v)
            .map(|(a, b)| (a - b).abs())
            .fold(0f32, f32::max);
        assert!(err <= 1e-5, "seed {seed}: image differs by {err:e}");
        let f64s = |v: &[f32]| v.iter().map(|&x| x as f64).collect::<Vec<f64>>();
        for (what, a, b) in [
            ("means", &gs.means, &gv.means),
            ("quats", &gs.quats, &gv.quats),
            ("scales", &gs.scales, &gv.scales),
            ("opacities", &gs.opacities, &gv.opacities),
            ("features", &gs.features, &gv.features),
            ("background", &gs.background, &gv.background),
        ] {
            let (a, b) = (f64s(a), f64s(b));
            let rel = max_rel_err(&a, &b, max_abs(&a).max(1e-12));
            assert!(
                rel <= 1e-4,
                "seed {seed}: {what} gradients differ by {rel:e} of their scale"
            );
        }
    }
}

// ---------------------------------------------------------------- covariance and rotation inputs

/// `Σ = R(q̂)·diag(s)²·R(q̂)ᵀ` per Gaussian as the `[N, 6]` upper triangle, computed here
/// independently of the library, and the rotation matrices `[N, 3, 3]`.
fn covariances_of(d: &SceneData) -> (Vec<f64>, Vec<f64>) {
    let (mut covars, mut rotations) = (vec![], vec![]);
    for i in 0..d.len() {
        let q = std::array::from_fn(|k| d.quats[4 * i + k]);
        let s = std::array::from_fn(|k| d.scales[3 * i + k]);
        let (r, upper) = common::quat_scale_covariance(q, s);
        covars.extend(upper);
        rotations.extend(r.iter().flatten());
    }
    (covars, rotations)
}

fn covariance_scene<'a>(d: &'a SceneData, covars: &'a [f64]) -> Scene<'a, f64> {
    Scene {
        shape: Shape::Covariance { covars },
        ..d.scene()
    }
}

/// Covariance input renders what the same Gaussians give as quaternions and scales, and its
/// gradient (with respect to the six upper-triangle numbers) matches central differences.
#[test]
fn covariance_input_matches_quaternions_and_finite_differences() {
    for (seed, mode) in [(71, RasterMode::Classic), (72, RasterMode::Antialiased)] {
        let d = SceneData::random(seed, 9, 2, 1.0);
        let (covars, _) = covariances_of(&d);
        let camera = test_camera(40, 34);
        let cam = CameraParams::<f64>::from_camera(&camera);
        let opts = RenderOptions {
            mode,
            depth: true,
            ..Default::default()
        };
        let quat = cpu::forward(&d.scene(), &cam, opts);
        let scene = covariance_scene(&d, &covars);
        let cov = cpu::forward(&scene, &cam, opts);
        let err = max_rel_err(&quat.rendered, &cov.rendered, 1.0);
        assert!(err < 1e-12, "seed {seed}: images differ by {err:e}");
        let v = weights(seed + 3, cov.rendered.len());
        let grads = cpu::backward(&scene, &cam, opts, cov.view(), &v);
        assert!(grads.quats.is_empty() && grads.scales.is_empty());
        let quat_grads = cpu::backward(&d.scene(), &cam, opts, quat.view(), &v);
        let err = max_rel_err(&grads.means, &quat_grads.means, max_abs(&quat_grads.means));
        assert!(err < 1e-9, "seed {seed}: mean gradients differ by {err:e}");
        let h = 1e-6;
        let numeric: Vec<f64> = (0..covars.len())
            .map(|i| {
                let (mut plus, mut minus) = (covars.clone(), covars.clone());
                plus[i] += h;
                minus[i] -= h;
                (loss(&covariance_scene(&d, &plus), &cam, opts, &v)
                    - loss(&covariance_scene(&d, &minus), &cam, opts, &v))
                    / (2.0 * h)
            })
            .collect();
        let scale = max_abs(&numeric).max(1e-3);
        let err = max_rel_err(&grads.covars, &numeric, scale);
        assert!(max_abs(&grads.covars) > 0.0, "covariance gradient is zero");
        assert!(
            err < 1e-5,
            "seed {seed}: covars gradient off by {err:.3e} of {scale:.3e}"
        );
    }
}

/// A covariance that is not positive definite (or not finite) culls its Gaussian: nothing
/// drawn, zero gradients, no NaN anywhere.
#[test]
fn invalid_covariances_are_culled() {
    let d = SceneData::random(73, 4, 3, 0.3);
    let (mut covars, _) = covariances_of(&d);
    covars[0] = -covars[0]; // xx < 0
    covars[6 + 1] = 10.0; // |xy| > √(xx·yy): 2×2 minor < 0
    covars[12 + 5] = f64::NAN;
    let camera = test_camera(32, 32);
    let cam = CameraParams::<f64>::from_camera(&camera);
    let opts = RenderOptions::default();
    let scene = covariance_scene(&d, &covars);
    let fwd = cpu::forward(&scene, &cam, opts);
    let v = weights(5, fwd.rendered.len());
    let g = cpu::backward(&scene, &cam, opts, fwd.view(), &v);
    assert!(fwd.rendered.iter().all(|x| x.is_finite()));
    for i in 0..3 {
        assert_eq!(
            fwd.projected[i * 10 + 7],
            0.0,
            "Gaussian {i} should be culled"
        );
        assert!(g.covars[6 * i..6 * i + 6].iter().all(|&x| x == 0.0));
        assert_eq!(g.opacities[i], 0.0);
    }
    assert!(
        fwd.projected[3 * 10 + 7] > 0.0,
        "the valid Gaussian is drawn"
    );
}

/// Through the Burn op: `render_covariances` of `CovarianceGaussians::from_rotations(R, s)` is
/// `render` of the quaternions giving `R`, and autodiff reaches `rotations` and `scales`: the
/// scale gradients agree with the quaternion path's, and the rotation gradient contracted with
/// `∂R/∂q` gives its quaternion gradient.
#[test]
fn rotation_matrix_input_matches_quaternions_through_the_op() {
    let device = autodiff_device();
    let d = SceneData::random(74, 40, 3, 1.0);
    let camera = test_camera(48, 40);
    let n = d.len();
    let (_, rotations) = covariances_of(&d);
    let f32s = |v: &[f64]| v.iter().map(|&x| x as f32).collect::<Vec<f32>>();
    let opts = RenderOptions {
        depth: true,
        ..Default::default()
    };
    let loss_of = |out: &pica::splat::SplatOutput| {
        let [h, w, c] = out.features.dims();
        let v = Tensor::<3>::from_data(
            TensorData::new(f32s(&weights(9, h * w * c)), [h, w, c]),
            &device,
        );
        (out.features.clone() * v).sum() + out.alpha.clone().sum()
    };
    // Quaternion path.
    let g = d.gaussians(&device);
    let (quats, scales) = (
        g.quats.clone().require_grad(),
        g.scales.clone().require_grad(),
    );
    let gq = Gaussians {
        quats: quats.clone(),
        scales: scales.clone(),
        ..g.clone()
    };
    let out_q = render(&gq, &camera, d.background(&device), opts).unwrap();
    let grads_q = loss_of(&out_q).backward();
    // Rotation-matrix path.
    let rot = Tensor::<3>::from_data(TensorData::new(f32s(&rotations), [n, 3, 3]), &device)
        .require_grad();
    let scales_r = g.scales.clone().require_grad();
    let gc = CovarianceGaussians::from_rotations(
        g.means.clone(),
        rot.clone(),
        scales_r.clone(),
        g.opacities.clone(),
        g.features.clone(),
    )
    .unwrap();
    let out_r = render_covariances(&gc, &camera, d.background(&device), opts).unwrap();
    let grads_r = loss_of(&out_r).backward();

    let img_err = flat(out_q.features.clone())
        .iter()
        .zip(flat(out_r.features.clone()))
        .map(|(a, b)| (a - b).abs())
        .fold(0f32, f32::max);
    assert!(img_err < 1e-5, "images differ by {img_err:e}");
    let to64 = |v: Vec<f32>| v.iter().map(|&x| x as f64).collect::<Vec<f64>>();
    let vs_q = to64(flat(scales.grad(&grads_q).unwrap()));
    let vs_r = flat(
        scales_r
            .grad(&grads_r)
            .expect("gradient reaches the scales"),
    );
    assert_close(
        "scales (rotation path vs quaternion path)",
        &vs_r,
        &vs_q,
        1e-3,
    );
    // ∂L/∂q from ∂L/∂R through R(q̂), q̂ = q/|q| (the formulas of `covariances_of`).
    let v_rot = to64(flat3(
        rot.grad(&grads_r).expect("gradient reaches the rotations"),
    ));
    let vq_q = to64(flat(quats.grad(&grads_q).unwrap()));
    let mut vq_r = vec![0.0; 4 * n];
    for i in 0..n {
        let q = &d.quats[4 * i..4 * i + 4];
        let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
        let eps = 1e-6;
        let rot_of = |qq: [f64; 4]| {
            let mut dd = d.clone();
            dd.quats[4 * i..4 * i + 4].copy_from_slice(&qq);
            covariances_of(&dd).1[9 * i..9 * i + 9].to_vec()
        };
        for k in 0..4 {
            let (mut qp, mut qm) = ([q[0], q[1], q[2], q[3]], [q[0], q[1], q[2], q[3]]);
            qp[k] += eps * norm;
            qm[k] -= eps * norm;
            let (rp, rm) = (rot_of(qp), rot_of(qm));
            vq_r[4 * i + k] = (0..9)
                .map(|e| v_rot[9 * i + e] * (rp[e] - rm[e]) / (2.0 * eps * norm))
                .sum::<f64>();
        }
    }
    let vq_r32: Vec<f32> = vq_r.iter().map(|&x| x as f32).collect();
    assert_close("quats (via ∂L/∂R) vs quaternion path", &vq_r32, &vq_q, 2e-3);
}

fn flat3(t: Tensor<3>) -> Vec<f32> {
    t.into_data().to_vec::<f32>().unwrap()
}

/// Wrong shapes are clear errors naming the input, not panics.
#[test]
fn bad_shapes_are_errors() {
    let device = Device::ndarray();
    let camera = test_camera(16, 16);
    let d = SceneData::random(51, 4, 3, 1.0);
    let mut g = d.gaussians(&device);
    g.scales = Tensor::<2>::ones([4, 2], &device);
    let err = render(&g, &camera, d.background(&device), RenderOptions::default()).unwrap_err();
    assert!(err.to_string().contains("scales"), "{err}");
    let g = d.gaussians(&device);
    let err = render(
        &g,
        &camera,
        Tensor::<1>::zeros([2], &device),
        RenderOptions::default(),
    )
    .unwrap_err();
    assert!(err.to_string().contains("background"), "{err}");
    let mut g = d.gaussians(&device);
    g.features = Tensor::<2>::zeros([4, 0], &device);
    assert!(
        render(
            &g,
            &camera,
            Tensor::<1>::zeros([0], &device),
            RenderOptions::default()
        )
        .is_err()
    );
}
