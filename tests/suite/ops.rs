//! The networks' host ops (`pica::ops`) against Burn's own tensor ops, forward and backward
//! (Burn's autodiff of `select`, `select_assign`, `matmul`, ReLU and the LayerNorm formula is the
//! independent reference), at sizes on both sides of the ops' parallel split; then a whole GNN
//! step, its outputs and parameter gradients, on both paths.

#![allow(deprecated)] // burn 0.22 marks NdArray deprecated in favour of Flex.

use burn::tensor::{Device, Int, Tensor, TensorData};
use glam::Vec3;
use pica::cloth::Material;
use pica::cloth::garment::Garment;
use pica::cloth::gnn::{ClothGnn, ClothGraph, GnnConfig, NodeType, StepState};
use pica::cloth::scene::pinned_square;
use pica::ops::{OpsPath, gather_rows, layer_norm, linear, scatter_add_rows, set_ops_path};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};

fn values(rng: &mut StdRng, n: usize) -> Vec<f32> {
    (0..n).map(|_| rng.random_range(-1.0f32..1.0)).collect()
}

fn matrix(v: Vec<f32>, rows: usize, cols: usize, device: &Device) -> Tensor<2> {
    Tensor::from_data(TensorData::new(v, [rows, cols]), device)
}

fn vector(v: Vec<f32>, device: &Device) -> Tensor<1> {
    let n = v.len();
    Tensor::from_data(TensorData::new(v, [n]), device)
}

fn indices(v: &[usize], device: &Device) -> Tensor<1, Int> {
    let data: Vec<i64> = v.iter().map(|&i| i as i64).collect();
    Tensor::from_data(TensorData::new(data, [v.len()]), device)
}

/// A tensor's values (shared with `ops_gaussians`).
pub(crate) fn host<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().try_to_vec::<f32>().unwrap()
}

/// `max |a − b| / max(max |b|, 1e-12)`.
pub(crate) fn rel(a: &[f32], b: &[f32]) -> f64 {
    assert_eq!(a.len(), b.len());
    let scale = b.iter().fold(0.0f32, |m, v| m.max(v.abs())).max(1e-12) as f64;
    a.iter()
        .zip(b)
        .fold(0.0f32, |m, (x, y)| m.max((x - y).abs())) as f64
        / scale
}

/// Runs `f` on each path and returns both results (Burn's first).
pub(crate) fn both<T>(mut f: impl FnMut() -> T) -> (T, T) {
    let old = set_ops_path(OpsPath::Burn);
    let reference = f();
    set_ops_path(OpsPath::Auto);
    let ours = f();
    set_ops_path(old);
    (reference, ours)
}

#[test]
fn gather_and_scatter_match_burn_bit_for_bit_with_adjoint_gradients() {
    let device = Device::ndarray().autodiff();
    let mut rng = StdRng::seed_from_u64(3);
    // Small (serial) and large (rayon: edges × width ≥ 2¹⁵) cases; repeated and unused rows.
    for (n, e, w) in [(7usize, 19usize, 5usize), (300, 3000, 24)] {
        let src = values(&mut rng, n * w);
        let msg = values(&mut rng, e * w);
        let rows: Vec<usize> = (0..e).map(|k| (k * 7 + k * k) % (n - 1)).collect();
        let probe_e = values(&mut rng, e * w);
        let probe_n = values(&mut rng, n * w);
        let run = || {
            let s = matrix(src.clone(), n, w, &device).require_grad();
            let m = matrix(msg.clone(), e, w, &device).require_grad();
            let g = gather_rows(s.clone(), indices(&rows, &device));
            let a = scatter_add_rows(m.clone(), indices(&rows, &device), n);
            let loss = (g.clone() * matrix(probe_e.clone(), e, w, &device)).sum()
                + (a.clone() * matrix(probe_n.clone(), n, w, &device)).sum();
            let grads = loss.backward();
            (
                host(g),
                host(a),
                host(s.grad(&grads).unwrap()),
                host(m.grad(&grads).unwrap()),
            )
        };
        let (burn, ours) = both(run);
        assert_eq!(ours.0, burn.0, "gather forward");
        assert_eq!(ours.1, burn.1, "scatter forward (summed in edge order)");
        assert!(rel(&ours.2, &burn.2) < 1e-6, "gather backward");
        assert_eq!(ours.3, burn.3, "scatter backward (a gather)");
        // Adjointness: ⟨gather(x), y⟩ = ⟨x, scatter(y)⟩, here with x = src, y = probe_e.
        let lhs: f64 = ours
            .0
            .iter()
            .zip(&probe_e)
            .map(|(a, b)| (a * b) as f64)
            .sum();
        let plain = Device::ndarray();
        let scattered = host(scatter_add_rows(
            matrix(probe_e.clone(), e, w, &plain),
            indices(&rows, &plain),
            n,
        ));
        let rhs: f64 = src
            .iter()
            .zip(&scattered)
            .map(|(a, b)| (a * b) as f64)
            .sum();
        assert!(
            (lhs - rhs).abs() < 1e-4 * lhs.abs().max(1.0),
            "{lhs} vs {rhs}"
        );
        // The last row is never gathered into: its scatter row is zero.
        assert!(ours.1[(n - 1) * w..].iter().all(|&v| v == 0.0));
    }
}

#[test]
#[should_panic(expected = "outside 0..4")]
fn gather_refuses_an_index_out_of_range() {
    let device = Device::ndarray();
    let src = matrix(vec![1.0; 8], 4, 2, &device);
    let _ = host(gather_rows(src, indices(&[0, 4], &device)));
}

#[test]
fn linear_matches_burn_forward_and_backward() {
    let device = Device::ndarray().autodiff();
    let mut rng = StdRng::seed_from_u64(11);
    for (rows, d_in, d_out) in [(5usize, 3usize, 4usize), (900, 48, 32)] {
        for relu_input in [false, true] {
            let x = values(&mut rng, rows * d_in);
            let w = values(&mut rng, d_in * d_out);
            let b = values(&mut rng, d_out);
            let probe = values(&mut rng, rows * d_out);
            let run = || {
                let xt = matrix(x.clone(), rows, d_in, &device).require_grad();
                let wt = matrix(w.clone(), d_in, d_out, &device).require_grad();
                let bt = vector(b.clone(), &device).require_grad();
                let y = linear(xt.clone(), wt.clone(), bt.clone(), relu_input);
                let grads = (y.clone() * matrix(probe.clone(), rows, d_out, &device))
                    .sum()
                    .backward();
                [
                    host(y),
                    host(xt.grad(&grads).unwrap()),
                    host(wt.grad(&grads).unwrap()),
                    host(bt.grad(&grads).unwrap()),
                ]
            };
            let (burn, ours) = both(run);
            for (k, name) in ["y", "∂x", "∂W", "∂b"].iter().enumerate() {
                let r = rel(&ours[k], &burn[k]);
                assert!(
                    r < 2e-6,
                    "{name} ({rows}×{d_in}→{d_out}, relu {relu_input}): {r:e}"
                );
            }
            if relu_input {
                // Inputs at or below zero pass no gradient.
                for (g, v) in ours[1].iter().zip(&x) {
                    if *v <= 0.0 {
                        assert_eq!(*g, 0.0);
                    }
                }
            }
        }
    }
}

#[test]
fn linear_gradient_matches_finite_differences() {
    // f64 central differences of the host forward (in f32, step 1e-2 on a smooth probe).
    let device = Device::ndarray();
    let ad = device.clone().autodiff();
    let mut rng = StdRng::seed_from_u64(5);
    let (rows, d_in, d_out) = (4, 3, 2);
    let x = values(&mut rng, rows * d_in);
    let w = values(&mut rng, d_in * d_out);
    let b = values(&mut rng, d_out);
    let probe = values(&mut rng, rows * d_out);
    let loss = |x: &[f32], w: &[f32], dev: &Device| {
        let y = linear(
            matrix(x.to_vec(), rows, d_in, dev),
            matrix(w.to_vec(), d_in, d_out, dev),
            vector(b.clone(), dev),
            false,
        );
        host(y)
            .iter()
            .zip(&probe)
            .map(|(a, p)| (a * p) as f64)
            .sum::<f64>()
    };
    let wt = matrix(w.clone(), d_in, d_out, &ad).require_grad();
    let y = linear(
        matrix(x.clone(), rows, d_in, &ad),
        wt.clone(),
        vector(b.clone(), &ad),
        false,
    );
    let grads = (y * matrix(probe.clone(), rows, d_out, &ad))
        .sum()
        .backward();
    let analytic = host(wt.grad(&grads).unwrap());
    let h = 1e-2f32;
    for k in 0..w.len() {
        let (mut up, mut down) = (w.clone(), w.clone());
        up[k] += h;
        down[k] -= h;
        let fd = (loss(&x, &up, &device) - loss(&x, &down, &device)) / (2.0 * h as f64);
        assert!(
            (fd - analytic[k] as f64).abs() < 1e-4,
            "∂W[{k}]: {fd} vs {}",
            analytic[k]
        );
    }
}

#[test]
fn layer_norm_matches_burn_forward_and_backward() {
    let device = Device::ndarray().autodiff();
    let mut rng = StdRng::seed_from_u64(17);
    // Small, and over several rayon tasks (rows × width > 2¹⁴).
    for (rows, d) in [(3usize, 5usize), (1200, 32)] {
        let x: Vec<f32> = values(&mut rng, rows * d)
            .iter()
            .map(|v| 3.0 * v + 0.5)
            .collect();
        let gamma: Vec<f32> = values(&mut rng, d).iter().map(|v| 1.0 + 0.3 * v).collect();
        let beta = values(&mut rng, d);
        let probe = values(&mut rng, rows * d);
        let run = || {
            let xt = matrix(x.clone(), rows, d, &device).require_grad();
            let gt = vector(gamma.clone(), &device).require_grad();
            let bt = vector(beta.clone(), &device).require_grad();
            let y = layer_norm(xt.clone(), gt.clone(), bt.clone(), 1e-5);
            let grads = (y.clone() * matrix(probe.clone(), rows, d, &device))
                .sum()
                .backward();
            [
                host(y),
                host(xt.grad(&grads).unwrap()),
                host(gt.grad(&grads).unwrap()),
                host(bt.grad(&grads).unwrap()),
            ]
        };
        let (burn, ours) = both(run);
        for (k, name) in ["y", "∂x", "∂γ", "∂β"].iter().enumerate() {
            let r = rel(&ours[k], &burn[k]);
            assert!(r < 1e-5, "{name} ({rows}×{d}): {r:e}");
        }
        // The normalisation is invariant to shifting a row, so each row of ∂x sums to zero.
        for row in ours[1].chunks_exact(d) {
            let s: f32 = row.iter().sum();
            let m = row.iter().fold(0.0f32, |a, v| a.max(v.abs()));
            assert!(
                s.abs() < 1e-4 * m.max(1e-3) * d as f32,
                "row gradient sum {s}"
            );
        }
    }
}

/// A pinned square above a plate, one GNN step on an autodiff device.
fn gnn_step(width: usize) -> (Vec<f32>, Vec<(String, Vec<f32>)>) {
    let device = Device::ndarray().autodiff();
    let s = pinned_square(7, 0.2, 0.012);
    let faces: Vec<[u32; 3]> = s.faces.iter().map(|f| f.map(|v| v as u32)).collect();
    let garment = Garment::from_f64(s.rest.clone(), faces).unwrap();
    let config = GnnConfig {
        latent_size: width,
        seed: 9,
        ..GnnConfig::hood_postcvpr()
    };
    let graph = ClothGraph::new(&garment, &s.pinned, config.coarse_levels).unwrap();
    let mut gnn = ClothGnn::new(config, &device).unwrap();
    // A plate of body vertices 1 cm under the cloth, so body edges exist.
    let (mut body, mut body_faces) = (Vec::new(), Vec::new());
    let k = 8u32;
    for i in 0..k {
        for j in 0..k {
            body.push(Vec3::new(
                -0.12 + 0.24 * i as f32 / (k - 1) as f32,
                -0.01,
                -0.12 + 0.24 * j as f32 / (k - 1) as f32,
            ));
        }
    }
    for i in 0..k - 1 {
        for j in 0..k - 1 {
            let v = i * k + j;
            body_faces.push([v, v + 1, v + k]);
            body_faces.push([v + 1, v + k + 1, v + k]);
        }
    }
    let cloth: Vec<Vec3> = s
        .rest
        .iter()
        .enumerate()
        .map(|(i, p)| p.as_vec3() + Vec3::new(0.0, 0.003 * (i % 3) as f32, 0.0))
        .collect();
    let vel: Vec<Vec3> = (0..cloth.len())
        .map(|i| Vec3::new(0.001 * (i % 4) as f32, -0.002, 0.0))
        .collect();
    let types = vec![NodeType::Obstacle; body.len()];
    let state = StepState {
        cloth_prev: &cloth,
        cloth_pos: &cloth,
        cloth_target: &cloth,
        cloth_velocity: &vel,
        body_prev: &body,
        body_pos: &body,
        body_next: &body,
        body_faces: &body_faces,
        body_type: &types,
        timestep: 1.0 / 30.0,
        material: Material::default(),
    };
    gnn.step_accumulating(&graph, &state).unwrap();
    let out = gnn.step(&graph, &state).unwrap();
    let accel = out.acceleration;
    let grads = (accel.clone() * accel.clone()).sum().backward();
    let net = &gnn.network;
    let block = &net.blocks[3];
    let named: Vec<(String, Tensor<2>)> = vec![
        (
            "node_encoder.0.W".into(),
            net.node_encoder.layers[0].weight.val(),
        ),
        (
            "mesh_encoder.2.W".into(),
            net.mesh_encoder.layers[2].weight.val(),
        ),
        (
            "block3.edge0.0.W".into(),
            block.edge_mlps[0].layers[0].weight.val(),
        ),
        (
            "block3.node.1.W".into(),
            block.node_mlp.layers[1].weight.val(),
        ),
        ("decoder.2.W".into(), net.decoder.layers[2].weight.val()),
        ("type_embedding".into(), net.node_type_embedding.val()),
    ];
    let mut out_grads: Vec<(String, Vec<f32>)> = named
        .into_iter()
        .map(|(name, p)| (name, host(p.grad(&grads).unwrap())))
        .collect();
    let gamma = block.edge_mlps[0].norm.as_ref().unwrap().gamma.val();
    out_grads.push((
        "block3.edge0.norm.γ".into(),
        host(gamma.grad(&grads).unwrap()),
    ));
    (host(accel), out_grads)
}

#[test]
fn gnn_step_and_its_gradients_match_on_both_paths() {
    let (burn, ours) = both(|| gnn_step(16));
    let r = rel(&ours.0, &burn.0);
    assert!(r < 1e-4, "accelerations: {r:e}");
    for ((name, a), (_, b)) in ours.1.iter().zip(&burn.1) {
        assert!(
            b.iter().any(|v| *v != 0.0),
            "{name}: a zero reference gradient"
        );
        let r = rel(a, b);
        assert!(r < 1e-3, "{name}: {r:e}");
    }
}
