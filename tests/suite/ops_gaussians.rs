//! `pica::ops::mesh_gaussians` (a mesh layer's Gaussians as one host op with its own backward)
//! against Burn's autodiff of the same chain of tensor ops (`OpsPath::Burn`), forward and
//! backward for every input; its backward against central finite differences; a zero-area face.

#![allow(deprecated)] // burn 0.22 marks NdArray deprecated in favour of Flex.

use burn::tensor::{Device, Tensor, TensorData};
use glam::Vec3;
use pica::geometry::{FaceIndex, icosphere};
use pica::ops::{MeshGaussianTensors, OpsPath, mesh_gaussians, set_ops_path};

use super::ops::{both, host, rel};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};

fn values(rng: &mut StdRng, n: usize, lo: f32, hi: f32) -> Vec<f32> {
    (0..n).map(|_| rng.random_range(lo..hi)).collect()
}

fn matrix(v: Vec<f32>, rows: usize, cols: usize, device: &Device) -> Tensor<2> {
    Tensor::from_data(TensorData::new(v, [rows, cols]), device)
}

/// A layer's inputs: posed vertices, faces, a `[k, 3]` layout, offsets, log-scales.
#[derive(Clone)]
struct Layer {
    posed: Vec<f32>,
    faces: Vec<[u32; 3]>,
    k: usize,
    layout: Vec<f32>,
    offsets: Vec<f32>,
    log_scales: Vec<f32>,
}

impl Layer {
    /// An icosphere with jittered vertices and random per-Gaussian parameters.
    fn random(subdivisions: usize, k: usize, rng: &mut StdRng) -> Self {
        let mesh = icosphere(subdivisions, 0.7);
        let posed: Vec<f32> = mesh
            .positions
            .iter()
            .flat_map(|p| {
                let jitter = Vec3::new(
                    rng.random_range(-0.02..0.02),
                    rng.random_range(-0.02..0.02),
                    rng.random_range(-0.02..0.02),
                );
                (*p + jitter).to_array()
            })
            .collect();
        Self::with_faces(posed, mesh.faces, k, rng)
    }

    fn with_faces(posed: Vec<f32>, faces: Vec<[u32; 3]>, k: usize, rng: &mut StdRng) -> Self {
        let layout: Vec<f32> = (0..k)
            .flat_map(|_| {
                let b = values(rng, 3, 0.1, 1.0);
                let s: f32 = b.iter().sum();
                b.into_iter().map(move |x| x / s)
            })
            .collect();
        let n = faces.len() * k;
        Self {
            posed,
            faces,
            k,
            layout,
            offsets: values(rng, n, -0.05, 0.05),
            log_scales: values(rng, 2 * n, -1.5, 0.5),
        }
    }

    fn n(&self) -> usize {
        self.faces.len() * self.k
    }

    fn v(&self) -> usize {
        self.posed.len() / 3
    }
}

const FLAT: f32 = 1e-3;

/// Random weights of the four outputs (means, quats, scales, rotation).
struct Probe([Vec<f32>; 4]);

impl Probe {
    fn new(layer: &Layer, rng: &mut StdRng) -> Self {
        let (n, f) = (layer.n(), layer.faces.len());
        Self([
            values(rng, 3 * n, -1.0, 1.0),
            values(rng, 4 * n, -1.0, 1.0),
            values(rng, 3 * n, -1.0, 1.0),
            values(rng, 9 * f, -1.0, 1.0),
        ])
    }

    /// `Σ_o Σ w_o ⊙ output_o` in f64 from host values.
    fn loss(&self, out: &[Vec<f32>; 4]) -> f64 {
        self.0
            .iter()
            .zip(out)
            .map(|(w, o)| {
                w.iter()
                    .zip(o)
                    .map(|(a, b)| *a as f64 * *b as f64)
                    .sum::<f64>()
            })
            .sum()
    }
}

fn outputs(g: &MeshGaussianTensors) -> [Vec<f32>; 4] {
    [
        host(g.means.clone()),
        host(g.quats.clone()),
        host(g.scales.clone()),
        host(g.rotation.clone()),
    ]
}

/// The op's outputs and the gradients of the probe's loss w.r.t. posed vertices, offsets and
/// log-scales, on the current path.
fn run(layer: &Layer, probe: &Probe, device: &Device) -> ([Vec<f32>; 4], [Vec<f32>; 3]) {
    let (n, v, k) = (layer.n(), layer.v(), layer.k);
    let posed = matrix(layer.posed.clone(), v, 3, device).require_grad();
    let offsets = matrix(layer.offsets.clone(), n, 1, device).require_grad();
    let log_scales = matrix(layer.log_scales.clone(), n, 2, device).require_grad();
    let index = FaceIndex::new(&layer.faces, device);
    let layout = matrix(layer.layout.clone(), k, 3, device);
    let g = mesh_gaussians(
        &posed,
        &index,
        &layout,
        offsets.clone(),
        log_scales.clone(),
        FLAT,
    )
    .unwrap();
    let f = layer.faces.len();
    let w = |i: usize, rows: usize, cols: usize| matrix(probe.0[i].clone(), rows, cols, device);
    let loss = (g.means.clone() * w(0, n, 3)).sum()
        + (g.quats.clone() * w(1, n, 4)).sum()
        + (g.scales.clone() * w(2, n, 3)).sum()
        + (g.rotation.clone().reshape([f, 9]) * w(3, f, 9)).sum();
    let grads = loss.backward();
    let grad = |t: &Tensor<2>| host(t.grad(&grads).expect("a gradient"));
    (
        outputs(&g),
        [grad(&posed), grad(&offsets), grad(&log_scales)],
    )
}

/// The forward alone, without autodiff, on the current path.
fn forward(layer: &Layer, device: &Device) -> [Vec<f32>; 4] {
    let (n, v, k) = (layer.n(), layer.v(), layer.k);
    let g = mesh_gaussians(
        &matrix(layer.posed.clone(), v, 3, device),
        &FaceIndex::new(&layer.faces, device),
        &matrix(layer.layout.clone(), k, 3, device),
        matrix(layer.offsets.clone(), n, 1, device),
        matrix(layer.log_scales.clone(), n, 2, device),
        FLAT,
    )
    .unwrap();
    outputs(&g)
}

const OUTPUTS: [&str; 4] = ["means", "quats", "scales", "rotation"];
const INPUTS: [&str; 3] = ["posed", "offsets", "log-scales"];

#[test]
fn mesh_gaussians_host_op_matches_burn_forward_and_gradients() {
    let mut rng = StdRng::seed_from_u64(11);
    // 80 faces (one rayon task) and 1280 (several), 1 and 4 Gaussians per face.
    for (subdivisions, k) in [(1usize, 4usize), (3, 1), (3, 4)] {
        let layer = Layer::random(subdivisions, k, &mut rng);
        let probe = Probe::new(&layer, &mut rng);
        let device = Device::ndarray().autodiff();
        let ((out_ref, grad_ref), (out, grad)) = both(|| run(&layer, &probe, &device));
        for (name, (a, b)) in OUTPUTS.iter().zip(out.iter().zip(&out_ref)) {
            let e = rel(a, b);
            assert!(e < 1e-5, "{name} ({subdivisions}, {k}): rel {e:e}");
        }
        for (name, (a, b)) in INPUTS.iter().zip(grad.iter().zip(&grad_ref)) {
            assert!(b.iter().any(|x| x.abs() > 1e-3), "{name}: a zero reference");
            let e = rel(a, b);
            assert!(e < 1e-4, "∂{name} ({subdivisions}, {k}): rel {e:e}");
        }
        // Without autodiff (rendering): the same values.
        let plain = Device::ndarray();
        let (fwd_ref, fwd) = both(|| forward(&layer, &plain));
        for (name, (a, b)) in OUTPUTS.iter().zip(fwd.iter().zip(&fwd_ref)) {
            let e = rel(a, b);
            assert!(e < 1e-5, "{name} without autodiff: rel {e:e}");
        }
        // The quaternions are unit and those of the frames' rotation (Rᵀ R = I for a
        // non-degenerate face).
        for q in out[1].chunks_exact(4) {
            let norm: f32 = q.iter().map(|x| x * x).sum::<f32>().sqrt();
            assert!((norm - 1.0).abs() < 1e-5, "|q| = {norm}");
        }
    }
}

#[test]
fn mesh_gaussians_host_backward_matches_central_differences() {
    let mut rng = StdRng::seed_from_u64(5);
    // 20 well-shaped faces, 3 Gaussians each.
    let layer = Layer::random(0, 3, &mut rng);
    let probe = Probe::new(&layer, &mut rng);
    let device = Device::ndarray().autodiff();
    let old = set_ops_path(OpsPath::Auto);
    let (_, grads) = run(&layer, &probe, &device);
    let plain = Device::ndarray();
    let loss_at = |l: &Layer| probe.loss(&forward(l, &plain));
    let h = 1e-3f32;
    for (input, analytic) in grads.iter().enumerate() {
        let mut numeric = vec![0.0f32; analytic.len()];
        for (i, slot) in numeric.iter_mut().enumerate() {
            let shifted = |delta: f32| {
                let mut l = layer.clone();
                let v = match input {
                    0 => &mut l.posed,
                    1 => &mut l.offsets,
                    _ => &mut l.log_scales,
                };
                v[i] += delta;
                loss_at(&l)
            };
            *slot = ((shifted(h) - shifted(-h)) / (2.0 * h as f64)) as f32;
        }
        let e = rel(analytic, &numeric);
        assert!(
            e < 3e-3,
            "∂{}: rel {e:e} against central differences",
            INPUTS[input]
        );
    }
    set_ops_path(old);
}

#[test]
fn mesh_gaussians_zero_area_face_matches_burn_and_stays_finite() {
    let mut rng = StdRng::seed_from_u64(8);
    // Face 0 is a proper triangle; face 1 is collinear (its cross product is exactly zero);
    // face 2 repeats a vertex.
    let posed = vec![
        0.0, 0.0, 0.0, //
        1.0, 0.0, 0.0, //
        0.0, 1.0, 0.0, //
        0.5, 0.0, 0.0, //
        0.25, 0.5, 0.75,
    ];
    let faces = vec![[0, 1, 2], [0, 3, 1], [4, 2, 2]];
    let layer = Layer::with_faces(posed, faces, 2, &mut rng);
    let probe = Probe::new(&layer, &mut rng);
    let device = Device::ndarray().autodiff();
    let ((out_ref, grad_ref), (out, grad)) = both(|| run(&layer, &probe, &device));
    for (name, (a, b)) in OUTPUTS.iter().zip(out.iter().zip(&out_ref)) {
        assert!(a.iter().all(|x| x.is_finite()), "{name} not finite");
        let e = rel(a, b);
        assert!(e < 1e-5, "{name}: rel {e:e}");
    }
    for (name, (a, b)) in INPUTS.iter().zip(grad.iter().zip(&grad_ref)) {
        assert!(a.iter().all(|x| x.is_finite()), "∂{name} not finite");
        let e = rel(a, b);
        assert!(e < 1e-4, "∂{name}: rel {e:e}");
    }
    // The degenerate faces' normals are zero (the tensor frames' semantics), their quaternions
    // still unit.
    let rotation = &out[3];
    for face in [1, 2] {
        let r = &rotation[9 * face..9 * face + 9];
        assert!(
            r[0].abs() + r[3].abs() + r[6].abs() < 1e-6,
            "face {face}: n ≠ 0"
        );
    }
    for q in out[1].chunks_exact(4) {
        let norm: f32 = q.iter().map(|x| x * x).sum::<f32>().sqrt();
        assert!((norm - 1.0).abs() < 1e-5, "|q| = {norm}");
    }
}

#[test]
fn mesh_gaussians_rejects_mismatched_shapes() {
    let mut rng = StdRng::seed_from_u64(2);
    let layer = Layer::random(0, 2, &mut rng);
    let device = Device::ndarray();
    let (n, v) = (layer.n(), layer.v());
    let index = FaceIndex::new(&layer.faces, &device);
    let posed = matrix(layer.posed.clone(), v, 3, &device);
    let layout = matrix(layer.layout.clone(), 2, 3, &device);
    let offsets = || matrix(layer.offsets.clone(), n, 1, &device);
    let log_scales = || matrix(layer.log_scales.clone(), n, 2, &device);
    let wrong_offsets = matrix(vec![0.0; n - 1], n - 1, 1, &device);
    assert!(mesh_gaussians(&posed, &index, &layout, wrong_offsets, log_scales(), FLAT).is_err());
    let wrong_scales = matrix(vec![0.0; n], n, 1, &device);
    assert!(mesh_gaussians(&posed, &index, &layout, offsets(), wrong_scales, FLAT).is_err());
    let few = posed.clone().narrow(0, 0, v - 1);
    assert!(mesh_gaussians(&few, &index, &layout, offsets(), log_scales(), FLAT).is_err());
    let bad_layout = matrix(vec![0.5; 4], 2, 2, &device);
    assert!(mesh_gaussians(&posed, &index, &bad_layout, offsets(), log_scales(), FLAT).is_err());
    assert!(mesh_gaussians(&posed, &index, &layout, offsets(), log_scales(), FLAT).is_ok());
}

/// Means `[F k, 3]`, rotations `[F, 3, 3]` (any matrices: the op does not assume orthonormal
/// ones), an eye `[1, 3]` and a probe `[F k, 3]`.
fn view_inputs(f: usize, k: usize, rng: &mut StdRng) -> [Vec<f32>; 4] {
    [
        values(rng, 3 * f * k, -1.0, 1.0),
        values(rng, 9 * f, -1.0, 1.0),
        vec![0.3, 2.5, -0.4],
        values(rng, 3 * f * k, -1.0, 1.0),
    ]
}

/// The directions and the gradients of `Σ probe ⊙ d'` w.r.t. means, rotation and eye.
fn run_view_dirs(inputs: &[Vec<f32>; 4], f: usize, device: &Device) -> [Vec<f32>; 4] {
    let n = inputs[0].len() / 3;
    let means = matrix(inputs[0].clone(), n, 3, device).require_grad();
    let rotation: Tensor<3> = matrix(inputs[1].clone(), f, 9, device)
        .reshape([f, 3, 3])
        .require_grad();
    let eye = matrix(inputs[2].clone(), 1, 3, device).require_grad();
    let d = pica::ops::canonical_view_dirs(means.clone(), rotation.clone(), eye.clone()).unwrap();
    let loss = (d.clone() * matrix(inputs[3].clone(), n, 3, device)).sum();
    let grads = loss.backward();
    [
        host(d),
        host(means.grad(&grads).unwrap()),
        host(rotation.grad(&grads).unwrap()),
        host(eye.grad(&grads).unwrap()),
    ]
}

#[test]
fn canonical_view_dirs_host_op_matches_burn_and_central_differences() {
    let mut rng = StdRng::seed_from_u64(21);
    let device = Device::ndarray().autodiff();
    // One rayon task and several.
    for (f, k) in [(7usize, 3usize), (900, 4)] {
        let inputs = view_inputs(f, k, &mut rng);
        let (reference, ours) = both(|| run_view_dirs(&inputs, f, &device));
        for (name, (a, b)) in ["dirs", "∂means", "∂rotation", "∂eye"]
            .iter()
            .zip(ours.iter().zip(&reference))
        {
            let e = rel(a, b);
            assert!(e < 1e-4, "{name} ({f} faces): rel {e:e}");
        }
    }
    // The host backward against central differences of the host forward (f64 loss).
    let (f, k) = (4, 2);
    let inputs = view_inputs(f, k, &mut rng);
    let old = set_ops_path(OpsPath::Auto);
    let analytic = run_view_dirs(&inputs, f, &device);
    let plain = Device::ndarray();
    let loss = |x: &[Vec<f32>; 4]| -> f64 {
        let n = f * k;
        let d = pica::ops::canonical_view_dirs(
            matrix(x[0].clone(), n, 3, &plain),
            matrix(x[1].clone(), f, 9, &plain).reshape([f, 3, 3]),
            matrix(x[2].clone(), 1, 3, &plain),
        )
        .unwrap();
        host(d)
            .iter()
            .zip(&x[3])
            .map(|(a, b)| *a as f64 * *b as f64)
            .sum()
    };
    let h = 1e-3f32;
    for input in 0..3 {
        let numeric: Vec<f32> = (0..inputs[input].len())
            .map(|i| {
                let at = |delta: f32| {
                    let mut x = inputs.clone();
                    x[input][i] += delta;
                    loss(&x)
                };
                ((at(h) - at(-h)) / (2.0 * h as f64)) as f32
            })
            .collect();
        let e = rel(&analytic[input + 1], &numeric);
        assert!(
            e < 3e-3,
            "input {input}: rel {e:e} against central differences"
        );
    }
    set_ops_path(old);
    // Shapes: an eye of the wrong width, Gaussians not a multiple of the faces.
    let bad_eye = matrix(vec![0.0; 2], 1, 2, &plain);
    let means = || matrix(inputs[0].clone(), f * k, 3, &plain);
    let rotation = || matrix(inputs[1].clone(), f, 9, &plain).reshape([f, 3, 3]);
    assert!(pica::ops::canonical_view_dirs(means(), rotation(), bad_eye).is_err());
    let odd = means().narrow(0, 0, f * k - 1);
    let eye = matrix(inputs[2].clone(), 1, 3, &plain);
    assert!(pica::ops::canonical_view_dirs(odd, rotation(), eye).is_err());
}
