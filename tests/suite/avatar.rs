//! Tests of the double-layer avatar (`pica::avatar`): Gaussian placement, frames and scales on
//! closed forms, posing against `body::lbs`, clothing skinning init, finite-difference gradients
//! of rendered pixels, regulariser closed forms, the PCA pose code, checkpoint round trips,
//! parameter groups, input errors and a small optimisation.
#![allow(deprecated)] // Device::ndarray

use burn::module::{Module, Param};
use burn::optim::AdamConfig;
use burn::store::ModuleRecord;
use burn::tensor::{Device, Tensor, TensorData};
use glam::{Mat3, Quat, Vec3};
use ndarray::{Array2, Array3};
use pica::avatar::regularizers::{
    CollisionGradient, CollisionPairing, EdgeStrain, HingePairs, LaplacianOperator, StrainRest,
    VertexNormals, collision_loss,
};
use pica::avatar::{
    Avatar, AvatarConfig, AvatarInit, ColorMode, GaussianInit, Layer, MeshGaussians, ParamGroup,
    SkinningTransfer, param_ids, transfer_weights,
};
use pica::body::{BodyModel, BodyParams, BodySequence, BodyTensors, PoseBatch, lbs, posed_mesh};
use pica::capture::Camera;
use pica::geometry::{
    BaryLayout, FaceIndex, Mesh, PointTree, face_normals, icosphere, points_tensor, sample_faces,
};
use rand::SeedableRng;
use std::collections::HashSet;

// ---------------------------------------------------------------- fixtures

fn device() -> Device {
    Device::ndarray().autodiff()
}

fn host<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().to_vec::<f32>().expect("f32 tensor")
}

fn smoothstep(x: f32) -> f32 {
    let t = x.clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// A three-joint body on an icosphere (root, upper, lower), with one shape direction (radial
/// growth) and small pose correctives, so every LBS term is exercised.
fn test_body() -> BodyModel {
    let mesh = icosphere(2, 0.3);
    let v = mesh.vertex_count();
    let mut v_template = Array2::zeros((v, 3));
    let mut weights = Array2::zeros((v, 3));
    let mut shapedirs = Array3::zeros((v, 3, 1));
    let mut posedirs = Array3::zeros((v, 3, 18));
    let mut j_regressor = Array2::zeros((3, v));
    let (mut up, mut down) = (0usize, 0usize);
    for (i, p) in mesh.positions.iter().enumerate() {
        for c in 0..3 {
            v_template[[i, c]] = p[c];
            shapedirs[[i, c, 0]] = 0.1 * p[c];
            for k in 0..18 {
                posedirs[[i, c, k]] = 0.002 * ((i * 7 + c * 3 + k) as f32).sin();
            }
        }
        let s = smoothstep((p.y + 0.2) / 0.4);
        weights[[i, 0]] = 0.2;
        weights[[i, 1]] = 0.8 * s;
        weights[[i, 2]] = 0.8 * (1.0 - s);
        if p.y > 0.15 {
            up += 1;
        }
        if p.y < -0.15 {
            down += 1;
        }
    }
    for (i, p) in mesh.positions.iter().enumerate() {
        j_regressor[[0, i]] = 1.0 / v as f32;
        if p.y > 0.15 {
            j_regressor[[1, i]] = 1.0 / up as f32;
        }
        if p.y < -0.15 {
            j_regressor[[2, i]] = 1.0 / down as f32;
        }
    }
    let model = BodyModel {
        v_template,
        faces: mesh.faces.clone(),
        shapedirs,
        exprdirs: Array3::zeros((v, 3, 0)),
        posedirs: Some(posedirs),
        j_regressor,
        weights,
        parents: vec![-1, 0, 0],
        joint_names: vec!["root".into(), "upper".into(), "lower".into()],
    };
    model
        .validate(std::path::Path::new("test body"))
        .expect("valid test body");
    model
}

/// A band of a slightly larger sphere around the body's middle: the "garment".
fn test_clothing() -> Mesh {
    let sphere = icosphere(2, 0.34);
    let keep: Vec<[u32; 3]> = sphere
        .faces
        .iter()
        .copied()
        .filter(|f| {
            let y: f32 = f
                .iter()
                .map(|&v| sphere.positions[v as usize].y)
                .sum::<f32>()
                / 3.0;
            (-0.25..0.05).contains(&y)
        })
        .collect();
    let mut map = vec![u32::MAX; sphere.vertex_count()];
    let mut positions = Vec::new();
    let faces = keep
        .iter()
        .map(|f| {
            f.map(|v| {
                if map[v as usize] == u32::MAX {
                    map[v as usize] = positions.len() as u32;
                    positions.push(sphere.positions[v as usize]);
                }
                map[v as usize]
            })
        })
        .collect();
    Mesh::new(positions, faces).expect("band")
}

/// `poses[t] = (root, upper, lower)` axis-angles, with translations.
fn sequence(poses: &[[[f32; 3]; 3]], transl: &[[f32; 3]]) -> BodySequence {
    let t = poses.len();
    BodySequence::new(
        "poses.npz",
        None,
        vec![0.1],
        Array2::from_shape_fn((t, 3), |(i, c)| poses[i][0][c]),
        Array3::from_shape_fn((t, 2, 3), |(i, j, c)| poses[i][j + 1][c]),
        Array2::zeros((t, 0)),
        Array2::from_shape_fn((t, 3), |(i, c)| transl[i][c]),
    )
    .expect("sequence")
}

fn training_sequence() -> BodySequence {
    sequence(
        &[
            [[0.0, 0.1, 0.0], [0.0, 0.0, 0.2], [0.1, 0.0, 0.0]],
            [[0.0, -0.1, 0.0], [0.1, 0.0, -0.1], [0.0, 0.2, 0.0]],
            [[0.05, 0.0, 0.0], [0.0, 0.3, 0.1], [-0.1, 0.0, 0.1]],
        ],
        &[[0.0, 0.0, 0.0], [0.01, 0.0, 0.0], [0.0, -0.01, 0.02]],
    )
}

fn init(clothing: bool) -> AvatarInit {
    AvatarInit {
        body: test_body(),
        poses: training_sequence(),
        clothing: clothing.then(test_clothing),
    }
}

fn small_config() -> AvatarConfig {
    AvatarConfig {
        points_per_face: 3,
        feature_dims: 8,
        color_hidden: 16,
        color_layers: 1,
        pose_code_dims: 4,
        latent_dims: 4,
        deform_hidden: 16,
        deform_layers: 1,
        deform_frequencies: 2,
        anneal_start: 0.0,
        anneal_end: 0.5,
        ..AvatarConfig::default()
    }
}

/// [`small_config`] with PICA's nearest-vertex skinning initialisation of the clothing.
fn nearest_skinning_config() -> AvatarConfig {
    let mut c = small_config();
    c.skinning.transfer = SkinningTransfer::Nearest;
    c
}

fn camera(eye: Vec3, size: u32) -> Camera {
    Camera::look_at(eye, Vec3::ZERO, Vec3::Y, 0.75, size, size).expect("camera")
}

fn front() -> Camera {
    camera(Vec3::new(0.0, 0.05, 1.2), 32)
}

fn assert_close(a: &[f32], b: &[f32], tol: f32, what: &str) {
    assert_eq!(a.len(), b.len(), "{what}: lengths");
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        assert!((x - y).abs() <= tol, "{what}[{i}]: {x} vs {y} (tol {tol})");
    }
}

fn mesh_flat(m: &Mesh) -> Vec<f32> {
    m.positions.iter().flat_map(|p| p.to_array()).collect()
}

// ---------------------------------------------------------------- MeshGaussians

fn layer_on(mesh: &Mesh, k: usize) -> MeshGaussians {
    let init = GaussianInit {
        points_per_face: k,
        flat_scale: 1e-4,
        scale: 0.4,
        opacity: 0.9,
        feature_dims: 2,
        feature_scale: 0.1,
    };
    MeshGaussians::new(
        mesh,
        Layer::Clothing,
        init,
        &mut rand::rngs::StdRng::seed_from_u64(3),
        &device(),
    )
    .expect("layer")
}

#[test]
fn means_lie_on_faces_and_move_along_the_normal() {
    let mesh = icosphere(1, 0.5);
    let mut layer = layer_on(&mesh, 4);
    let posed = points_tensor(&mesh.positions, &device());
    let on_face = sample_faces(mesh.face_count(), BaryLayout::Spread(4))
        .unwrap()
        .positions(&mesh)
        .unwrap();
    let expect: Vec<f32> = on_face.iter().flat_map(|p| p.to_array()).collect();
    let g = layer.gaussians(&posed).unwrap();
    assert_close(&host(g.means.clone()), &expect, 1e-6, "means at δ = 0");

    let n = layer.gaussian_count();
    let deltas: Vec<f32> = (0..n).map(|i| 0.01 * ((i % 5) as f32 - 2.0)).collect();
    layer.offsets = Param::from_tensor(Tensor::from_data(
        TensorData::new(deltas.clone(), [n, 1]),
        &device(),
    ));
    let moved = host(layer.gaussians(&posed).unwrap().means);
    let normals = face_normals(&mesh);
    for i in 0..n {
        let f = i / 4;
        let want = on_face[i] + deltas[i] * normals[f];
        assert_close(
            &moved[3 * i..3 * i + 3],
            &want.to_array(),
            1e-6,
            "offset mean",
        );
    }
}

#[test]
fn rotations_are_games_frames_and_scales_follow_the_formula() {
    let mesh = icosphere(1, 0.5);
    let mut layer = layer_on(&mesh, 2);
    let n = layer.gaussian_count();
    let raw: Vec<f32> = (0..2 * n).map(|i| -1.0 + 0.01 * i as f32).collect();
    layer.log_scales = Param::from_tensor(Tensor::from_data(
        TensorData::new(raw.clone(), [n, 2]),
        &device(),
    ));
    // A sheared copy so the frames are not all alike.
    let warped: Vec<Vec3> = mesh
        .positions
        .iter()
        .map(|p| Vec3::new(p.x + 0.3 * p.y, 1.5 * p.y, p.z - 0.2 * p.x))
        .collect();
    let wmesh = mesh.with_positions(warped.clone()).unwrap();
    let g = layer.gaussians(&points_tensor(&warped, &device())).unwrap();
    let quats = host(g.quats);
    let scales = host(g.scales);
    let normals = face_normals(&wmesh);
    for i in 0..n {
        let f = i / 2;
        let q = &quats[4 * i..4 * i + 4];
        let qn = (q.iter().map(|x| x * x).sum::<f32>()).sqrt();
        assert!((qn - 1.0).abs() < 1e-5, "quaternion {i} has norm {qn}");
        let r = Mat3::from_quat(Quat::from_xyzw(q[1], q[2], q[3], q[0]));
        let rtr = r.transpose() * r;
        assert!(rtr.abs_diff_eq(Mat3::IDENTITY, 1e-5), "RᵀR = {rtr}");
        assert!((r.determinant() - 1.0).abs() < 1e-5);
        let [p1, p2, p3] = wmesh.triangle(f);
        let c = (p1 + p2 + p3) / 3.0;
        assert!(
            r.x_axis.abs_diff_eq(normals[f], 1e-5),
            "first axis = normal"
        );
        assert!(
            r.y_axis.abs_diff_eq((p1 - c).normalize(), 1e-5),
            "second axis"
        );
        let want = [
            1e-4,
            (p1 - c).length() * raw[2 * i].exp(),
            (p2 - c).length() * raw[2 * i + 1].exp(),
        ];
        assert_close(&scales[3 * i..3 * i + 3], &want, 1e-6, "scales");
    }
}

// ---------------------------------------------------------------- posing

#[test]
fn rest_pose_reproduces_the_templates_and_poses_match_body_lbs() {
    let rest = sequence(&[[[0.0; 3]; 3]], &[[0.0; 3]]);
    let mut rest_init = init(true);
    rest_init.poses = rest;
    // With β = 0.1 the rest body is the shaped template (shape dir = 0.1·p).
    let av = Avatar::new(&rest_init, &small_config(), &device()).unwrap();
    let m = av.posed_meshes(0).unwrap();
    let shaped: Vec<f32> = mesh_flat(&rest_init.body.template_mesh())
        .iter()
        .map(|x| x * 1.01)
        .collect();
    assert_close(&mesh_flat(&m.body), &shaped, 1e-5, "rest body");
    assert_close(
        &mesh_flat(m.clothing.as_ref().unwrap()),
        &mesh_flat(&test_clothing()),
        1e-5,
        "rest clothing",
    );

    // Posed training frames against body::lbs and the nearest-vertex skinning of the garment.
    let init = init(true);
    let av = Avatar::new(&init, &nearest_skinning_config(), &device()).unwrap();
    let body = BodyTensors::new(&init.body, &device());
    let cloth = test_clothing();
    let tree = PointTree::new(&init.body.template_mesh().positions).unwrap();
    let nearest_w: Vec<f32> = cloth
        .positions
        .iter()
        .flat_map(|p| {
            let v = tree.nearest(*p).unwrap().index as usize;
            init.body.weights.row(v).to_vec()
        })
        .collect();
    let w = Tensor::from_data(
        TensorData::new(nearest_w, [cloth.vertex_count(), 3]),
        &device(),
    );
    for t in 0..3 {
        let params = init.poses.frame(t).unwrap();
        let want = posed_mesh(&init.body, &params, &device()).unwrap();
        let got = av.posed_meshes(t).unwrap();
        assert_close(&mesh_flat(&got.body), &mesh_flat(&want), 2e-5, "posed body");
        let out = lbs(&body, &PoseBatch::from_params(&[params], &body).unwrap()).unwrap();
        let cloth_want = out.skin(
            w.clone(),
            points_tensor(&cloth.positions, &device()).unsqueeze_dim(0),
        );
        assert_close(
            &mesh_flat(got.clothing.as_ref().unwrap()),
            &host(cloth_want),
            2e-5,
            "posed clothing",
        );
    }
}

#[test]
fn clothing_weights_are_a_partition_of_unity_equal_to_the_nearest_body_vertex() {
    let init = init(true);
    // The weights come from the rest body at the sequence's shape (β = 0.1 here).
    let shaped = init.body.shaped(init.poses.betas()).unwrap();
    // The smoothed initialisation is `transfer_weights` of the config.
    let mut smoothed_config = small_config();
    smoothed_config.skinning.transfer = SkinningTransfer::Smoothed;
    let smoothed = Avatar::new(&init, &smoothed_config, &device()).unwrap();
    let want = transfer_weights(
        &shaped,
        &test_clothing().positions,
        &smoothed_config.skinning,
    )
    .unwrap();
    assert_close(
        &host(smoothed.skinning.as_ref().unwrap().weights()),
        &want.iter().copied().collect::<Vec<_>>(),
        1e-6,
        "smoothed weights",
    );
    let av = Avatar::new(&init, &nearest_skinning_config(), &device()).unwrap();
    let skin = av.skinning.as_ref().unwrap();
    let w = host(skin.weights());
    let cloth = test_clothing();
    let tree = PointTree::new(&shaped.template_mesh().positions).unwrap();
    for (i, p) in cloth.positions.iter().enumerate() {
        let row = &w[3 * i..3 * i + 3];
        assert!(
            (row.iter().sum::<f32>() - 1.0).abs() < 1e-6,
            "row {i} sums to 1"
        );
        let v = tree.nearest(*p).unwrap().index as usize;
        assert_eq!(skin.initial_nearest()[i] as usize, v);
        assert_close(
            row,
            &shaped.weights.row(v).to_vec(),
            1e-6,
            "nearest weights",
        );
    }
    // Still a partition of unity after arbitrary logits.
    let mut av = av;
    let vc = cloth.vertex_count();
    let logits: Vec<f32> = (0..3 * vc).map(|i| ((i * 13) % 7) as f32 - 3.0).collect();
    av.skinning.as_mut().unwrap().logits = Param::from_tensor(Tensor::from_data(
        TensorData::new(logits, [vc, 3]),
        &device(),
    ));
    let w = host(av.skinning.as_ref().unwrap().weights());
    for row in w.chunks(3) {
        assert!((row.iter().sum::<f32>() - 1.0).abs() < 1e-6);
        assert!(row.iter().all(|&x| x > 0.0));
    }
}

// ---------------------------------------------------------------- gradients

/// Fixed pseudo-random weights in [0, 1].
fn pixel_weights(n: usize, salt: u64) -> Vec<f32> {
    (0..n)
        .map(|i| {
            let x = ((i as u64 + 1) ^ (salt << 32)).wrapping_mul(0x9E37_79B9_7F4A_7C15);
            ((x >> 40) as f32) / (1u64 << 24) as f32
        })
        .collect()
}

struct Probe {
    rgb_w: Vec<f32>,
    label_w: Vec<f32>,
}

impl Probe {
    fn new(px: usize) -> Self {
        Self {
            rgb_w: pixel_weights(px * 3, 1),
            label_w: pixel_weights(px, 2),
        }
    }

    fn tensor_loss(&self, av: &Avatar, cam: &Camera, progress: f32) -> Tensor<1> {
        let r = av.render(1, cam, [0.2, 0.3, 0.4], progress).unwrap();
        let [h, w, _] = r.rgb.dims();
        let d = r.rgb.device();
        let rw = Tensor::<3>::from_data(TensorData::new(self.rgb_w.clone(), [h, w, 3]), &d);
        let lw = Tensor::<2>::from_data(TensorData::new(self.label_w.clone(), [h, w]), &d);
        (r.rgb * rw).sum() + (r.label * lw).sum().mul_scalar(0.5)
    }

    /// The same loss accumulated in f64 on the host.
    fn host_loss(&self, av: &Avatar, cam: &Camera, progress: f32) -> f64 {
        let r = av.render(1, cam, [0.2, 0.3, 0.4], progress).unwrap();
        let rgb = host(r.rgb);
        let label = host(r.label);
        let a: f64 = rgb
            .iter()
            .zip(&self.rgb_w)
            .map(|(x, w)| *x as f64 * *w as f64)
            .sum();
        let b: f64 = label
            .iter()
            .zip(&self.label_w)
            .map(|(x, w)| *x as f64 * *w as f64)
            .sum();
        a + 0.5 * b
    }
}

/// Central finite difference of the host loss in the largest-gradient entry of one parameter,
/// against the autodiff gradient.
fn check_gradient<const D: usize>(
    name: &str,
    av: &Avatar,
    get: fn(&mut Avatar) -> &mut Param<Tensor<D>>,
    h: f32,
    rel_tol: f64,
) {
    let cam = front();
    let probe = Probe::new(32 * 32);
    let progress = 0.8;
    let mut a = av.clone();
    let grads = probe.tensor_loss(&a, &cam, progress).backward();
    let p = get(&mut a);
    let g = host(
        p.val()
            .grad(&grads)
            .expect("gradient reaches the parameter"),
    );
    let (i, gi) = g
        .iter()
        .copied()
        .enumerate()
        .max_by(|x, y| x.1.abs().total_cmp(&y.1.abs()))
        .unwrap();
    assert!(gi.abs() > 1e-3, "{name}: gradient vanishes ({gi})");
    let at = |step: f32| {
        let mut b = av.clone();
        let p = get(&mut b);
        let val = p.val();
        let shape = val.shape();
        let mut v = host(val);
        v[i] += step;
        *p = Param::from_tensor(Tensor::from_data(TensorData::new(v, shape), &device()));
        probe.host_loss(&b, &cam, progress)
    };
    let fd = (at(h) - at(-h)) / (2.0 * h as f64);
    let err = (fd - gi as f64).abs();
    assert!(
        err <= rel_tol * (gi.abs() as f64) + 1e-3,
        "{name}[{i}]: autodiff {gi}, finite difference {fd}"
    );
}

#[test]
fn rendered_pixels_have_correct_gradients() {
    let cfg = AvatarConfig {
        points_per_face: 1,
        ..small_config()
    };
    let mut av = Avatar::new(&init(true), &cfg, &device()).unwrap();
    // Move off the symmetric initial state: non-zero offsets and non-uniform opacity.
    let n = av.body.gaussian_count();
    let d: Vec<f32> = (0..n).map(|i| 0.003 * ((i % 7) as f32 - 3.0)).collect();
    av.body.offsets = Param::from_tensor(Tensor::from_data(TensorData::new(d, [n, 1]), &device()));
    // The rendered loss is only piecewise smooth (the 1/255 alpha cut, depth-order swaps of
    // overlapping flat Gaussians), so FD steps are moderate and the tolerance 12%; the exact
    // gradients of everything before the rasterizer are checked at 1% by
    // `gaussian_parameters_have_exact_gradients`.
    check_gradient("body vertex", &av, |a| &mut a.body.vertices, 1e-3, 0.12);
    check_gradient(
        "clothing vertex",
        &av,
        |a| &mut a.clothing.as_mut().unwrap().vertices,
        1e-3,
        0.12,
    );
    check_gradient("offset δ", &av, |a| &mut a.body.offsets, 3e-4, 0.05);
    check_gradient("log-scale s2", &av, |a| &mut a.body.log_scales, 3e-3, 0.1);
    check_gradient(
        "opacity logit",
        &av,
        |a| &mut a.body.opacity_logits,
        6e-2,
        0.12,
    );
    check_gradient(
        "colour-MLP weight",
        &av,
        |a| &mut a.color.as_mut().unwrap().mlp.output.weight,
        1e-2,
        0.02,
    );
    check_gradient("body pose", &av, |a| &mut a.frames.pose, 2e-3, 0.12);
    check_gradient(
        "skinning logit",
        &av,
        |a| &mut a.skinning.as_mut().unwrap().logits,
        2e-2,
        0.12,
    );
}

// ---------------------------------------------------------------- regularisers

#[test]
fn normal_consistency_is_zero_on_a_flat_mesh_and_one_minus_cos_on_a_fold() {
    let flat = Mesh::new(
        vec![
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(1.0, 1.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
            Vec3::new(2.0, 0.0, 0.0),
            Vec3::new(2.0, 1.0, 0.0),
        ],
        vec![[0, 1, 2], [0, 2, 3], [1, 4, 5], [1, 5, 2]],
    )
    .unwrap();
    let d = device();
    let hinges = HingePairs::new(&flat, &d);
    assert_eq!(hinges.len(), 3);
    let idx = FaceIndex::new(&flat.faces, &d);
    let v = host(
        hinges
            .normal_consistency(&points_tensor(&flat.positions, &d), &idx)
            .unwrap(),
    );
    assert!(v[0].abs() < 1e-7, "flat: {}", v[0]);
    // Fold the second square up by angle φ about x = 1: two of three hinges stay flat.
    let phi = 0.7f32;
    let mut folded = flat.positions.clone();
    for i in [4, 5] {
        folded[i] = Vec3::new(1.0 + phi.cos(), folded[i].y, phi.sin());
    }
    let v = host(
        hinges
            .normal_consistency(&points_tensor(&folded, &d), &idx)
            .unwrap(),
    );
    let want = (1.0 - phi.cos()) / 3.0;
    assert!((v[0] - want).abs() < 1e-6, "fold: {} vs {want}", v[0]);
}

#[test]
fn collision_penalty_is_cubic_inside_and_zero_outside() {
    let d = device();
    // Body: a unit square in z = 0 facing +z.
    let body = vec![
        Vec3::new(-1.0, -1.0, 0.0),
        Vec3::new(1.0, -1.0, 0.0),
        Vec3::new(1.0, 1.0, 0.0),
        Vec3::new(-1.0, 1.0, 0.0),
    ];
    let faces = vec![[0, 1, 2], [0, 2, 3]];
    let normals = VertexNormals::new(&faces, &d);
    let body_t = points_tensor(&body, &d);
    let eps = 0.002f32;
    let inside = Vec3::new(0.9, 0.8, -0.01);
    let outside = Vec3::new(-0.9, 0.9, 0.05);
    let loss = |pts: &[Vec3]| {
        let c = points_tensor(pts, &d).require_grad();
        let l = collision_loss(
            &c,
            &body_t,
            &normals,
            eps,
            CollisionPairing::NearestVertex,
            3,
        )
        .unwrap();
        let g = host(c.grad(&l.clone().backward()).unwrap());
        (host(l)[0], g)
    };
    let (v, g) = loss(&[inside]);
    let pen = eps + 0.01;
    assert!((v - pen.powi(3)).abs() < 1e-10, "inside: {v}");
    // ∂/∂z of (ε − z)³ = −3 (ε − z)².
    assert!((g[2] + 3.0 * pen * pen).abs() < 1e-7, "gradient {g:?}");
    assert_eq!(loss(&[outside]).0, 0.0);
    let (v, _) = loss(&[inside, outside]);
    assert!(
        (v - pen.powi(3) / 2.0).abs() < 1e-10,
        "mean over vertices: {v}"
    );
}

/// Points a depth below each face centroid of an icosahedron (about 0.25 from every vertex).
fn below_face_centroids(body: &Mesh, depth: f32) -> Vec<Vec3> {
    let n = face_normals(body);
    (0..body.face_count())
        .map(|f| {
            let [a, b, c] = body.triangle(f);
            (a + b + c) / 3.0 - depth * n[f]
        })
        .collect()
}

#[test]
fn closest_point_collision_is_the_signed_distance_to_the_surface() {
    let d = device();
    let body = icosphere(0, 1.0);
    let normals = VertexNormals::new(&body.faces, &d);
    let body_t = points_tensor(&body.positions, &d);
    let (eps, depth) = (0.002f32, 0.01f32);
    let inside = below_face_centroids(&body, depth);
    let loss = |pts: &[Vec3], pairing, power| {
        host(
            collision_loss(
                &points_tensor(pts, &d),
                &body_t,
                &normals,
                eps,
                pairing,
                power,
            )
            .unwrap(),
        )[0]
    };
    for power in [1, 2, 3] {
        let v = loss(&inside, CollisionPairing::ClosestPoint, power);
        let want = (eps + depth).powi(power);
        assert!(
            (v - want).abs() < 1e-4 * want,
            "power {power}: {v} vs {want}"
        );
    }
    // 1 cm outside every face: no penalty.
    let outside = below_face_centroids(&body, -0.01);
    assert_eq!(loss(&outside, CollisionPairing::ClosestPoint, 3), 0.0);
    // PICA's nearest-vertex pairing reads these points as ~37 cm deep (the centroid's offset
    // along the vertex normal of a corner), the error the closest point removes.
    let nearest = loss(&inside, CollisionPairing::NearestVertex, 3);
    let closest = loss(&inside, CollisionPairing::ClosestPoint, 3);
    assert!(
        nearest > 1e3 * closest,
        "nearest {nearest} vs closest {closest}"
    );
}

#[test]
fn closest_point_collision_gradients_match_finite_differences() {
    let d = device();
    let body = icosphere(0, 1.0);
    let normals = VertexNormals::new(&body.faces, &d);
    let eps = 0.05f32;
    // Varied depths, some outside the margin (no gradient), away from face edges.
    let cloth: Vec<Vec3> = below_face_centroids(&body, 0.0)
        .iter()
        .enumerate()
        .map(|(i, &p)| {
            p * (1.0 - 0.01 * (i % 7) as f32) + Vec3::new(0.01, -0.02, 0.015) * (i % 3) as f32
        })
        .collect();
    let eval = |cloth: &[Vec3], body_pos: &[Vec3]| -> f64 {
        let l = collision_loss(
            &points_tensor(cloth, &d),
            &points_tensor(body_pos, &d),
            &normals,
            eps,
            CollisionPairing::ClosestPoint,
            3,
        )
        .unwrap();
        f64::from(host(l)[0])
    };
    let c = points_tensor(&cloth, &d).require_grad();
    let b = points_tensor(&body.positions, &d).require_grad();
    let l = collision_loss(&c, &b, &normals, eps, CollisionPairing::ClosestPoint, 3).unwrap();
    assert!(host(l.clone())[0] > 0.0);
    let grads = l.backward();
    let gc = host(c.grad(&grads).unwrap());
    let gb = host(b.grad(&grads).unwrap());
    let scale = gc.iter().chain(&gb).fold(0f32, |m, g| m.max(g.abs()));
    assert!(scale > 0.0);
    let h = 1e-3f32;
    let check = |analytic: &[f32], which: &str, perturb: &dyn Fn(usize, f32) -> f64| {
        for (k, &a) in analytic.iter().enumerate() {
            let fd = (perturb(k, h) - perturb(k, -h)) / (2.0 * h as f64);
            assert!(
                (fd - a as f64).abs() < 2e-2 * scale as f64,
                "{which}[{k}]: autodiff {a} vs finite difference {fd}"
            );
        }
    };
    check(&gc, "cloth", &|k, dx| {
        let mut p = cloth.clone();
        p[k / 3][k % 3] += dx;
        eval(&p, &body.positions)
    });
    check(&gb, "body", &|k, dx| {
        let mut p = body.positions.clone();
        p[k / 3][k % 3] += dx;
        eval(&cloth, &p)
    });
}

#[test]
fn laplacian_loss_vanishes_for_translations_and_matches_a_closed_form() {
    let d = device();
    let mesh = icosphere(1, 1.0);
    let op = LaplacianOperator::uniform(&mesh, &d).unwrap();
    let v = mesh.vertex_count();
    let shift = Tensor::<2>::ones([v, 3], &d).mul_scalar(0.3);
    assert!(host(op.loss(shift).unwrap())[0].abs() < 1e-10);
    // One vertex displaced by u: (Lu)_0 = −u, (Lu)_j = u/d_j for each neighbour j.
    let mut u = vec![0f32; 3 * v];
    u[2] = 0.1;
    let adj = pica::geometry::vertex_vertex_adjacency(&mesh);
    let want: f32 = (0.01
        + adj
            .row(0)
            .iter()
            .map(|&j| 0.01 / (adj.degree(j as usize) as f32).powi(2))
            .sum::<f32>())
        / v as f32;
    let got = host(
        op.loss(Tensor::from_data(TensorData::new(u, [v, 3]), &d))
            .unwrap(),
    )[0];
    assert!((got - want).abs() < 1e-9, "{got} vs {want}");
    // Cotangent operator: also zero for translations.
    let cot = LaplacianOperator::cotangent(&mesh, &d).unwrap();
    assert!(host(cot.loss(Tensor::<2>::ones([v, 3], &d)).unwrap())[0].abs() < 1e-10);
}

/// The edge-strain term against a reference computed in f64 on the host from the edge list
/// built here: zero under a rigid motion, `(s − 1)²` under a uniform scaling by `s` (stretch
/// and compression alike), the mean squared engineering strain of an arbitrary deformation, and
/// its gradient by central differences.
#[test]
fn edge_strain_is_the_mean_squared_edge_strain_and_its_gradient_matches_finite_differences() {
    let d = device();
    let mesh = icosphere(1, 0.5);
    let op = EdgeStrain::new(&mesh, &d);
    let mut edges = std::collections::BTreeSet::new();
    for f in &mesh.faces {
        for k in 0..3 {
            let (a, b) = (f[k], f[(k + 1) % 3]);
            edges.insert((a.min(b), a.max(b)));
        }
    }
    assert_eq!(op.len(), edges.len());
    let reference = |x: &[Vec3]| -> f64 {
        edges
            .iter()
            .map(|&(a, b)| {
                let l = |p: &[Vec3]| (p[a as usize] - p[b as usize]).as_dvec3().length();
                (l(x) / l(&mesh.positions) - 1.0).powi(2)
            })
            .sum::<f64>()
            / edges.len() as f64
    };
    let eval = |x: &[Vec3]| -> f64 { f64::from(host(op.loss(points_tensor(x, &d)).unwrap())[0]) };
    let rot = Quat::from_axis_angle(Vec3::new(1.0, 2.0, -0.5).normalize(), 0.9);
    let rigid: Vec<Vec3> = mesh
        .positions
        .iter()
        .map(|&p| rot * p + Vec3::new(0.3, -1.0, 2.0))
        .collect();
    assert!(eval(&rigid).abs() < 1e-10, "rigid: {}", eval(&rigid));
    for s in [1.1f32, 0.9] {
        let scaled: Vec<Vec3> = mesh.positions.iter().map(|&p| p * s).collect();
        let want = (f64::from(s) - 1.0).powi(2);
        assert!(
            (eval(&scaled) - want).abs() < 1e-4 * want,
            "×{s}: {} vs {want}",
            eval(&scaled)
        );
    }
    // An arbitrary deformation: stretch along x, shear, a bump on a few vertices.
    let deformed: Vec<Vec3> = mesh
        .positions
        .iter()
        .enumerate()
        .map(|(i, &p)| {
            Vec3::new(1.2 * p.x + 0.1 * p.y, 0.9 * p.y, p.z) + Vec3::Z * 0.03 * (i % 4) as f32
        })
        .collect();
    let (got, want) = (eval(&deformed), reference(&deformed));
    assert!(
        want > 1e-3 && (got - want).abs() < 1e-5 * want,
        "{got} vs {want}"
    );
    let x = points_tensor(&deformed, &d).require_grad();
    let g = host(x.grad(&op.loss(x.clone()).unwrap().backward()).unwrap());
    let scale = g.iter().fold(0f32, |m, v| m.max(v.abs()));
    assert!(scale > 0.0);
    let h = 1e-3f32;
    for (k, &a) in g.iter().enumerate() {
        let mut p = deformed.clone();
        p[k / 3][k % 3] += h;
        let plus = reference(&p);
        p[k / 3][k % 3] -= 2.0 * h;
        let fd = (plus - reference(&p)) / (2.0 * f64::from(h));
        assert!(
            (fd - f64::from(a)).abs() < 1e-3 * f64::from(scale),
            "[{k}]: autodiff {a} vs finite difference {fd}"
        );
    }
    // A collapsed edge keeps the value and gradient finite; shape errors name the input.
    let mut collapsed = mesh.positions.clone();
    let &(a, b) = edges.iter().next().unwrap();
    collapsed[b as usize] = collapsed[a as usize];
    let x = points_tensor(&collapsed, &d).require_grad();
    let l = op.loss(x.clone()).unwrap();
    assert!(host(l.clone())[0].is_finite());
    assert!(
        host(x.grad(&l.backward()).unwrap())
            .iter()
            .all(|v| v.is_finite())
    );
    let e = op.loss(Tensor::<2>::zeros([3, 3], &d)).unwrap_err();
    assert!(e.to_string().contains("edge strain positions"), "{e}");
}

/// `avatar.strain_rest`: with `"first-frame"` the initial clothing is unstrained at training
/// frame 0 and strained at the other frames; with `"canonical"` frame 0's LBS already strains
/// it (the fixture's frame 0 bends both joints).
#[test]
fn the_first_frame_strain_rest_is_unstrained_at_frame_zero() {
    let strain = |rest: StrainRest, t: usize| {
        let config = AvatarConfig {
            strain_rest: rest,
            ..small_config()
        };
        let av = Avatar::new(&init(true), &config, &device()).unwrap();
        f64::from(host(av.regularizers(t).unwrap().strain)[0])
    };
    let (first0, first1) = (
        strain(StrainRest::FirstFrame, 0),
        strain(StrainRest::FirstFrame, 1),
    );
    let canonical0 = strain(StrainRest::Canonical, 0);
    assert!(first0 < 1e-10, "frame 0 against itself: {first0}");
    assert!(first1 > 1e-6, "frame 1 against frame 0: {first1}");
    assert!(
        canonical0 > 1e-6,
        "frame 0 against the canonical mesh: {canonical0}"
    );
    // A single-layer avatar has no strain term.
    let av = Avatar::new(&init(false), &small_config(), &device()).unwrap();
    assert_eq!(host(av.regularizers(1).unwrap().strain)[0], 0.0);
}

/// The clothing's skinning depth is its weights averaged over the joints' tree depths: the
/// fixture's root (depth 0) has two children (depth 1).
#[test]
fn clothing_skinning_depth_averages_the_joint_depths() {
    let av = Avatar::new(&init(true), &small_config(), &device()).unwrap();
    let depth = av
        .clothing_skinning_depth()
        .unwrap()
        .expect("a clothing layer");
    let w = host(av.skinning.as_ref().unwrap().weights());
    let j = 3;
    assert_eq!(depth.len() * j, w.len());
    for (v, d) in depth.iter().enumerate() {
        let want = w[v * j + 1] + w[v * j + 2];
        assert!((d - want).abs() < 1e-6, "vertex {v}: {d} vs {want}");
    }
    assert!(
        depth.iter().any(|d| *d > 0.5),
        "the fixture's clothing is skinned off the root"
    );
    let single = Avatar::new(&init(false), &small_config(), &device()).unwrap();
    assert!(single.clothing_skinning_depth().unwrap().is_none());
}

#[test]
fn avatar_regularisers_start_at_zero_and_measure_drift() {
    let mut av = Avatar::new(&init(true), &small_config(), &device()).unwrap();
    let r = av.regularizers(2).unwrap();
    assert_eq!(host(r.laplacian.clone())[0], 0.0);
    assert_eq!(host(r.distance.clone())[0], 0.0);
    assert!(host(r.normal)[0] > 0.0, "a sphere's hinges are not flat");
    assert!(host(r.collision)[0].is_finite());
    // Move body vertex 5 by (0, 0.02, 0) and frame 2's translation by 0.03 in x.
    let v = av.body.vertex_count();
    let mut p = host(av.body.vertices.val());
    p[3 * 5 + 1] += 0.02;
    av.body.vertices = Param::from_tensor(Tensor::from_data(TensorData::new(p, [v, 3]), &device()));
    let mut tr = host(av.frames.transl.val());
    tr[3 * 2] += 0.03;
    av.frames.transl =
        Param::from_tensor(Tensor::from_data(TensorData::new(tr, [3, 3]), &device()));
    let r = av.regularizers(2).unwrap();
    let want = 0.02f32.powi(2) / v as f32 + 0.03f32.powi(2) / 3.0;
    let got = host(r.distance)[0];
    assert!((got - want).abs() < 1e-8, "distance {got} vs {want}");
    assert!(host(r.laplacian)[0] > 0.0);
    // Clothing pushed inside the body gets a positive collision penalty.
    let mut av2 = Avatar::new(&init(true), &small_config(), &device()).unwrap();
    let c = av2.clothing.as_mut().unwrap();
    let vc = c.vertex_count();
    let shrunk: Vec<f32> = host(c.vertices.val()).iter().map(|x| 0.8 * x).collect();
    c.vertices = Param::from_tensor(Tensor::from_data(
        TensorData::new(shrunk, [vc, 3]),
        &device(),
    ));
    assert!(host(av2.regularizers(0).unwrap().collision)[0] > 1e-6);
}

/// `avatar.collision_gradient = "clothing"` holds the posed body fixed in the collision term:
/// the same penalty, the same gradient on the clothing, none on the body's vertices, and with
/// `"both"` (PICA's equation) the body is pushed in.
#[test]
fn collision_gradient_clothing_leaves_the_body_out() {
    let penetrating = |gradient: CollisionGradient| {
        let config = AvatarConfig {
            collision_gradient: gradient,
            collision_power: 2,
            ..small_config()
        };
        let mut av = Avatar::new(&init(true), &config, &device()).unwrap();
        let c = av.clothing.as_mut().unwrap();
        let vc = c.vertex_count();
        let shrunk: Vec<f32> = host(c.vertices.val()).iter().map(|x| 0.8 * x).collect();
        c.vertices = Param::from_tensor(Tensor::from_data(
            TensorData::new(shrunk, [vc, 3]),
            &device(),
        ));
        av
    };
    let grads_of = |av: &Avatar| {
        let collision = av.regularizers(0).unwrap().collision;
        let value = host(collision.clone())[0];
        let grads = collision.backward();
        let body = av.body.vertices.grad(&grads).map(host);
        let cloth = av
            .clothing
            .as_ref()
            .unwrap()
            .vertices
            .grad(&grads)
            .map(host);
        (
            value,
            body,
            cloth.expect("the clothing has a collision gradient"),
        )
    };
    let norm = |g: &[f32]| g.iter().map(|x| (*x as f64).powi(2)).sum::<f64>().sqrt();
    let (both, only) = (
        penetrating(CollisionGradient::Both),
        penetrating(CollisionGradient::Clothing),
    );
    let (v_both, body_both, cloth_both) = grads_of(&both);
    let (v_only, body_only, cloth_only) = grads_of(&only);
    assert!(v_both > 1e-6, "the shrunk clothing penetrates: {v_both}");
    assert_eq!(
        v_both, v_only,
        "the penalty's value does not depend on the setting"
    );
    assert_eq!(
        cloth_both, cloth_only,
        "the clothing's gradient is the same"
    );
    assert!(norm(&cloth_only) > 0.0);
    let body_both = body_both.expect("PICA's term pushes the body");
    assert!(
        norm(&body_both) > 1e-3 * norm(&cloth_both),
        "{}",
        norm(&body_both)
    );
    assert!(
        body_only.is_none_or(|g| norm(&g) == 0.0),
        "no gradient on the body with collision_gradient = clothing"
    );
}

/// The training step's single posing pass gives what `render` and `regularizers` give as two
/// calls: the same values, and gradients that agree to float rounding (the two paths sum the
/// same terms in another order).
#[test]
fn render_with_regularizers_matches_the_two_calls() {
    let av = Avatar::new(&init(true), &small_config(), &device()).unwrap();
    // One Adam step moves the deformers, latents and body parameters off their initial values.
    let av = adam_step(av, &front(), 0.01);
    let cam = front();
    let loss_of = |r: &pica::avatar::AvatarRender, reg: &pica::avatar::Regularizers| {
        r.rgb.clone().mean()
            + r.alpha.clone().mean()
            + reg.laplacian.clone()
            + reg.normal.clone()
            + reg.collision.clone().mul_scalar(1e3)
            + reg.distance.clone()
            + reg.strain.clone()
    };
    let r1 = av.render(1, &cam, [0.0; 3], 0.5).unwrap();
    let g1 = av.regularizers(1).unwrap();
    let (r2, g2, _) = av.render_with_regularizers(1, &cam, [0.0; 3], 0.5).unwrap();
    for (what, a, b) in [
        ("laplacian", &g1.laplacian, &g2.laplacian),
        ("normal", &g1.normal, &g2.normal),
        ("collision", &g1.collision, &g2.collision),
        ("distance", &g1.distance, &g2.distance),
        ("strain", &g1.strain, &g2.strain),
    ] {
        assert_eq!(host(a.clone()), host(b.clone()), "{what}");
    }
    assert!(host(g2.laplacian.clone())[0] > 0.0 && host(g2.distance.clone())[0] > 0.0);
    assert!(
        host(g2.strain.clone())[0] > 0.0,
        "posed clothing is strained against its rest"
    );
    assert_eq!(host(r1.rgb.clone()), host(r2.rgb.clone()), "image");
    let (grads1, grads2) = (loss_of(&r1, &g1).backward(), loss_of(&r2, &g2).backward());
    let cloth = av.clothing.as_ref().unwrap();
    let embedding = av.embedding.as_ref().unwrap();
    let pairs = [
        (
            "body vertices",
            av.body.vertices.grad(&grads1),
            av.body.vertices.grad(&grads2),
        ),
        (
            "clothing vertices",
            cloth.vertices.grad(&grads1),
            cloth.vertices.grad(&grads2),
        ),
        (
            "translation",
            av.frames.transl.grad(&grads1),
            av.frames.transl.grad(&grads2),
        ),
        ("latents", embedding.grad(&grads1), embedding.grad(&grads2)),
    ];
    for (what, a, b) in pairs {
        let (a, b) = (host(a.expect(what)), host(b.expect(what)));
        let scale = a.iter().fold(0f32, |m, x| m.max(x.abs()));
        assert!(scale > 0.0, "{what}: zero gradient");
        assert_close(&a, &b, 1e-5 * scale, what);
    }
    let (a, b) = (
        host(av.frames.pose.grad(&grads1).unwrap()),
        host(av.frames.pose.grad(&grads2).unwrap()),
    );
    assert_close(
        &a,
        &b,
        1e-5 * a.iter().fold(0f32, |m, x| m.max(x.abs())),
        "pose",
    );
}

// ---------------------------------------------------------------- pose code, novel poses

#[test]
fn pose_projection_returns_training_codes_and_reconstructs_training_poses() {
    let av = Avatar::new(&init(false), &small_config(), &device()).unwrap();
    let proj = av.pose_projection();
    // Three training poses span at most two directions after centring.
    assert_eq!(proj.code_dims(), 2);
    for t in 0..3 {
        let frame = training_sequence().frame(t).unwrap();
        let flat: Vec<f32> = frame.pose.joints.iter().flatten().copied().collect();
        let code = proj.project(&flat);
        let novel = host(av.novel_pose_code(&frame).unwrap().unwrap());
        assert_close(&novel, &code, 1e-6, "novel-pose code of a training pose");
        let tensor_code = host(proj.code_tensor(av.frames.joint_pose(t).unwrap()).unwrap());
        assert_close(&tensor_code, &code, 1e-5, "tensor code");
        assert_close(&proj.reconstruct(&code), &flat, 1e-5, "reconstruction");
    }
    // Unit variance over the training set.
    for k in 0..2 {
        let var: f32 = (0..3)
            .map(|t| {
                let f = training_sequence().frame(t).unwrap();
                let flat: Vec<f32> = f.pose.joints.iter().flatten().copied().collect();
                proj.project(&flat)[k].powi(2)
            })
            .sum::<f32>()
            / 3.0;
        assert!((var - 1.0).abs() < 1e-4, "component {k} variance {var}");
    }
    // A far-away pose is clamped into the training range.
    let mut wild = training_sequence().frame(0).unwrap();
    wild.pose.joints[0] = [3.0, -3.0, 3.0];
    let c = host(av.novel_pose_code(&wild).unwrap().unwrap());
    assert!(c.iter().all(|z| z.abs() < 2.0), "clamped code {c:?}");
}

#[test]
fn one_frame_avatar_renders_its_frame_as_a_novel_pose() {
    let mut one = init(true);
    one.poses = sequence(
        &[[[0.0, 0.2, 0.0], [0.0, 0.0, 0.3], [0.1, 0.0, 0.0]]],
        &[[0.0, 0.01, 0.0]],
    );
    let av = Avatar::new(&one, &small_config(), &device()).unwrap();
    let cam = front();
    let a = av.render(0, &cam, [1.0, 1.0, 1.0], 1.0).unwrap();
    let b = av
        .render_pose(&one.poses.frame(0).unwrap(), &cam, [1.0, 1.0, 1.0])
        .unwrap();
    assert_close(&host(a.rgb.clone()), &host(b.rgb), 1e-6, "rgb");
    assert_close(&host(a.label.clone()), &host(b.label), 1e-6, "label");
    let alpha = host(a.alpha);
    assert!(
        alpha.iter().cloned().fold(0.0, f32::max) > 0.9,
        "the avatar covers pixels"
    );
    // The label is 1 only where clothing is: some pixels are mostly clothing, some mostly body.
    let label = host(a.label);
    assert!(label.iter().any(|&l| l > 0.5));
    assert!(
        label
            .iter()
            .zip(&alpha)
            .any(|(&l, &al)| al > 0.9 && l < 0.1)
    );
}

// ---------------------------------------------------------------- groups, records

fn adam_step(av: Avatar, cam: &Camera, lr: f64) -> Avatar {
    let probe = Probe::new(32 * 32);
    let loss = probe.tensor_loss(&av, cam, 0.5);
    let mut grads = loss.backward();
    let mut av = av;
    for (_, g) in av.clone().grouped_grads(&mut grads) {
        let mut optim = AdamConfig::new().init();
        av = optim.step(lr, av, g);
    }
    av
}

#[test]
fn every_parameter_is_in_exactly_one_group() {
    for clothing in [true, false] {
        for color in [ColorMode::Mlp, ColorMode::Sh] {
            let cfg = AvatarConfig {
                color,
                sh_degree: 1,
                ..small_config()
            };
            let av = Avatar::new(&init(clothing), &cfg, &device()).unwrap();
            let all: HashSet<_> = param_ids(&av).into_iter().collect();
            let mut seen = HashSet::new();
            for g in ParamGroup::ALL {
                for id in av.group_ids(g) {
                    assert!(seen.insert(id), "{g:?}: parameter in two groups");
                }
            }
            assert_eq!(seen, all, "groups cover every parameter");
            // Every group that has parameters receives gradients.
            let probe = Probe::new(32 * 32);
            let mut grads = probe.tensor_loss(&av, &front(), 0.8).backward();
            for (g, gp) in av.grouped_grads(&mut grads) {
                let n = av.group_ids(g).len();
                if g == ParamGroup::Deformer || g == ParamGroup::Embedding && color == ColorMode::Sh
                {
                    // Zero-initialised output layers: only their last layer gets gradients first.
                    assert!(gp.len() <= n);
                } else {
                    assert_eq!(
                        gp.len(),
                        n,
                        "{g:?} gradients (clothing {clothing}, {color:?})"
                    );
                }
            }
        }
    }
}

#[test]
fn checkpoint_record_round_trip_restores_the_trained_avatar() {
    let init = init(true);
    let cfg = small_config();
    let cam = front();
    let trained = adam_step(Avatar::new(&init, &cfg, &device()).unwrap(), &cam, 0.05);
    let bytes = trained.clone().into_record().into_bytes().unwrap();
    let record = ModuleRecord::from_bytes(bytes).unwrap();
    let fresh = Avatar::new(&init, &cfg, &device()).unwrap();
    let before = host(fresh.render(1, &cam, [0.0; 3], 0.7).unwrap().rgb);
    let loaded = fresh.load_record(record);
    let want = host(trained.render(1, &cam, [0.0; 3], 0.7).unwrap().rgb);
    let got = host(loaded.render(1, &cam, [0.0; 3], 0.7).unwrap().rgb);
    assert!(
        before.iter().zip(&want).any(|(a, b)| (a - b).abs() > 1e-4),
        "the training step changed the render"
    );
    assert_eq!(got, want, "loaded avatar renders identically");
    assert_eq!(
        host(loaded.frames.pose.val()),
        host(trained.frames.pose.val())
    );
    assert_eq!(
        host(loaded.skinning.as_ref().unwrap().logits.val()),
        host(trained.skinning.as_ref().unwrap().logits.val())
    );
}

// ---------------------------------------------------------------- errors

#[test]
fn bad_inputs_give_errors_that_name_the_problem() {
    let av = Avatar::new(&init(true), &small_config(), &device()).unwrap();
    let cam = front();
    let e = av
        .render_pose(&BodyParams::rest(5), &cam, [0.0; 3])
        .unwrap_err()
        .to_string();
    assert!(e.contains("5 joints") && e.contains("3"), "{e}");
    let e = av.render(3, &cam, [0.0; 3], 0.5).unwrap_err().to_string();
    assert!(e.contains("frame") && e.contains("3 frames"), "{e}");
    let e = av.render(0, &cam, [0.0; 3], 1.5).unwrap_err().to_string();
    assert!(e.contains("progress"), "{e}");

    let mut bad = init(true);
    bad.clothing = Some(Mesh::new(vec![Vec3::ZERO], vec![]).unwrap());
    let e = Avatar::new(&bad, &small_config(), &device())
        .unwrap_err()
        .to_string();
    assert!(e.contains("Clothing mesh") && e.contains("face"), "{e}");

    let mut bad = init(false);
    bad.poses = BodySequence::new(
        "wrong.npz",
        None,
        vec![],
        Array2::zeros((1, 3)),
        Array3::zeros((1, 4, 3)),
        Array2::zeros((1, 0)),
        Array2::zeros((1, 3)),
    )
    .unwrap();
    let e = Avatar::new(&bad, &small_config(), &device())
        .unwrap_err()
        .to_string();
    assert!(e.contains("wrong.npz") && e.contains("3 joints"), "{e}");
}

// ---------------------------------------------------------------- learning

#[test]
fn avatar_learns_colours_and_offsets_from_renders() {
    let init = init(true);
    let cfg = small_config();
    let cams = [
        camera(Vec3::new(0.0, 0.05, 1.2), 32),
        camera(Vec3::new(1.1, 0.1, 0.4), 32),
    ];
    // Target: the same avatar with other features and normal offsets.
    let mut target = Avatar::new(&init, &cfg, &device()).unwrap();
    for layer in std::iter::once(&mut target.body).chain(target.clothing.as_mut()) {
        let [n, f] = layer.features.val().dims();
        let feats: Vec<f32> = pixel_weights(n * f, 9)
            .iter()
            .map(|x| 6.0 * x - 3.0)
            .collect();
        layer.features =
            Param::from_tensor(Tensor::from_data(TensorData::new(feats, [n, f]), &device()));
        let d: Vec<f32> = pixel_weights(n, 4)
            .iter()
            .map(|x| 0.01 * (x - 0.5))
            .collect();
        layer.offsets =
            Param::from_tensor(Tensor::from_data(TensorData::new(d, [n, 1]), &device()));
    }
    let images: Vec<Tensor<3>> = cams
        .iter()
        .map(|c| target.render(0, c, [0.0; 3], 1.0).unwrap().rgb.detach())
        .collect();
    let mut av = Avatar::new(&init, &cfg, &device()).unwrap();
    let mut optims: Vec<_> = ParamGroup::ALL
        .iter()
        .map(|_| AdamConfig::new().init())
        .collect();
    let lr = |g: ParamGroup| match g {
        ParamGroup::Features | ParamGroup::Color => 2e-2,
        ParamGroup::Offsets => 1e-3,
        _ => 0.0,
    };
    let loss_at = |av: &Avatar, i: usize| {
        (av.render(0, &cams[i], [0.0; 3], 1.0).unwrap().rgb - images[i].clone())
            .powi_scalar(2)
            .mean()
    };
    let total = |av: &Avatar| (0..2).map(|i| host(loss_at(av, i))[0]).sum::<f32>();
    let start = total(&av);
    for step in 0..30 {
        let mut grads = loss_at(&av, step % 2).backward();
        for ((g, gp), optim) in av
            .clone()
            .grouped_grads(&mut grads)
            .into_iter()
            .zip(&mut optims)
        {
            if lr(g) > 0.0 {
                av = optim.step(lr(g), av, gp);
            }
        }
    }
    let end = total(&av);
    assert!(
        end < start / 4.0,
        "loss {start} → {end}: expected a 4× drop"
    );
}

/// `Σ w · (means, quats, scales, opacities, rgb + label)` of the frame's Gaussians: a smooth
/// function of every parameter (no rasterizer discontinuities), for tight FD checks.
fn gaussian_loss(av: &Avatar, weights: &[f32]) -> (Tensor<1>, f64) {
    let g = av.frame_gaussians(1, &front(), 0.8).unwrap();
    let n = g.len();
    let flat = Tensor::cat(
        vec![
            g.means,
            g.quats,
            g.scales,
            g.opacities.reshape([n, 1]),
            g.features,
        ],
        1,
    ); // [N, 15]
    let w = Tensor::<2>::from_data(
        TensorData::new(weights[..n * 15].to_vec(), [n, 15]),
        &device(),
    );
    let host_v: f64 = host(flat.clone())
        .iter()
        .zip(weights)
        .map(|(a, b)| *a as f64 * *b as f64)
        .sum();
    ((flat * w).sum(), host_v)
}

fn check_smooth_gradient<const D: usize>(
    name: &str,
    av: &Avatar,
    get: fn(&mut Avatar) -> &mut Param<Tensor<D>>,
    h: f32,
) {
    let weights: Vec<f32> = pixel_weights(av.gaussian_count() * 15, 7)
        .iter()
        .map(|x| x - 0.5)
        .collect();
    let mut a = av.clone();
    let grads = gaussian_loss(&a, &weights).0.backward();
    let g = host(get(&mut a).val().grad(&grads).expect("gradient"));
    for i in [0, g.len() / 3, g.len() - 1] {
        let at = |step: f32| {
            let mut b = av.clone();
            let p = get(&mut b);
            let val = p.val();
            let shape = val.shape();
            let mut v = host(val);
            v[i] += step;
            *p = Param::from_tensor(Tensor::from_data(TensorData::new(v, shape), &device()));
            gaussian_loss(&b, &weights).1
        };
        let fd = (at(h) - at(-h)) / (2.0 * h as f64);
        let err = (fd - g[i] as f64).abs();
        assert!(
            err <= 0.01 * fd.abs().max(g[i].abs() as f64) + 5e-3,
            "{name}[{i}]: autodiff {}, finite difference {fd}",
            g[i]
        );
    }
}

#[test]
fn gaussian_parameters_have_exact_gradients() {
    let mut av = Avatar::new(&init(true), &small_config(), &device()).unwrap();
    let n = av.body.gaussian_count();
    let d: Vec<f32> = (0..n).map(|i| 0.003 * ((i % 7) as f32 - 3.0)).collect();
    av.body.offsets = Param::from_tensor(Tensor::from_data(TensorData::new(d, [n, 1]), &device()));
    check_smooth_gradient("body vertex", &av, |a| &mut a.body.vertices, 1e-3);
    check_smooth_gradient(
        "clothing vertex",
        &av,
        |a| &mut a.clothing.as_mut().unwrap().vertices,
        1e-3,
    );
    check_smooth_gradient("body pose", &av, |a| &mut a.frames.pose, 1e-3);
    check_smooth_gradient("translation", &av, |a| &mut a.frames.transl, 1e-3);
    check_smooth_gradient(
        "skinning logit",
        &av,
        |a| &mut a.skinning.as_mut().unwrap().logits,
        1e-2,
    );
    check_smooth_gradient("frame latent", &av, |a| a.embedding.as_mut().unwrap(), 1e-3);
}

// ---------------------------------------------------------------- appearance, config

#[test]
fn colour_mlp_ignores_pose_and_latent_until_annealed_in() {
    let cfg = small_config();
    assert_eq!(cfg.anneal_weight(0.0), 0.0);
    assert!((cfg.anneal_weight(0.25) - 0.5).abs() < 1e-6);
    assert_eq!(cfg.anneal_weight(0.9), 1.0);
    let av = Avatar::new(&init(false), &cfg, &device()).unwrap();
    let net = av.color.as_ref().unwrap();
    let d = device();
    let n = 5;
    let feats = Tensor::<2>::from_data(TensorData::new(pixel_weights(n * 8, 3), [n, 8]), &d);
    let dirs = Tensor::<2>::from_data(TensorData::new(pixel_weights(n * 3, 4), [n, 3]), &d);
    let code = |s: u64| {
        Some(Tensor::<2>::from_data(
            TensorData::new(pixel_weights(2, s), [1, 2]),
            &d,
        ))
    };
    let lat = |s: u64| {
        Some(Tensor::<2>::from_data(
            TensorData::new(pixel_weights(4, s), [1, 4]),
            &d,
        ))
    };
    let run = |c, l, w| host(net.forward(feats.clone(), dirs.clone(), c, l, w).unwrap());
    let a0 = run(code(1), lat(2), 0.0);
    assert_eq!(
        a0,
        run(code(5), lat(6), 0.0),
        "no pose/latent influence at weight 0"
    );
    assert!(a0.iter().all(|&c| c > 0.0 && c < 1.0), "sigmoid output");
    let a1 = run(code(1), lat(2), 1.0);
    let b1 = run(code(5), lat(6), 1.0);
    assert!(a1.iter().zip(&b1).any(|(x, y)| (x - y).abs() > 1e-4));
    assert!(
        net.forward(feats, dirs, None, lat(2), 1.0).is_err(),
        "missing pose code"
    );
}

#[test]
fn sh_mode_with_zero_coefficients_renders_mid_grey_and_cpu_inference_matches() {
    let cfg = AvatarConfig {
        color: ColorMode::Sh,
        sh_degree: 0,
        opacity_init: 0.99,
        ..small_config()
    };
    let av = Avatar::new(&init(false), &cfg, &device()).unwrap();
    let r = av.render(0, &front(), [0.0; 3], 1.0).unwrap();
    let (rgb, alpha) = (host(r.rgb), host(r.alpha));
    let mut covered = 0;
    for (px, &a) in alpha.iter().enumerate() {
        // Σ w c = 0.5 · alpha over a black background.
        for c in 0..3 {
            assert!((rgb[3 * px + c] - 0.5 * a).abs() < 1e-5, "pixel {px}");
        }
        covered += (a > 0.99) as usize;
    }
    assert!(covered > 50, "{covered} opaque pixels");
    // The same avatar on the plain (non-autodiff) device renders the same image.
    let plain = Avatar::new(&init(false), &cfg, &Device::ndarray()).unwrap();
    let p = host(plain.render(0, &front(), [0.0; 3], 1.0).unwrap().rgb);
    assert_close(&p, &rgb, 1e-6, "inference device");
}

#[test]
fn avatar_config_parses_rejects_unknown_keys_and_validates_ranges() {
    use pica::config::parse_config;
    let path = std::path::Path::new("demo.toml");
    let cfg: AvatarConfig =
        parse_config(path, "points_per_face = 7\ncolor = \"sh\"\n", &[]).unwrap();
    assert_eq!(cfg.points_per_face, 7);
    assert_eq!(cfg.color, ColorMode::Sh);
    let text = toml::to_string(&AvatarConfig::default()).unwrap();
    let back: AvatarConfig = parse_config(path, &text, &[]).unwrap();
    assert_eq!(back, AvatarConfig::default());
    let e = parse_config::<AvatarConfig>(path, "points_per_fase = 3\n", &[])
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("demo.toml") && e.contains("points_per_fase"),
        "{e}"
    );
    let e = parse_config::<AvatarConfig>(path, "points_per_face = 40\n", &[])
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("points_per_face") && e.contains("[1, 16]"),
        "{e}"
    );
    let e = parse_config::<AvatarConfig>(path, "anneal_start = 0.6\nanneal_end = 0.2\n", &[])
        .unwrap_err()
        .to_string();
    assert!(e.contains("anneal_end"), "{e}");
}

#[test]
fn checkpoint_files_round_trip_and_reject_mismatched_or_corrupt_records() {
    let init = init(true);
    let cfg = small_config();
    let cam = front();
    let trained = adam_step(Avatar::new(&init, &cfg, &device()).unwrap(), &cam, 0.05);
    let dir = std::env::temp_dir().join(format!("pica-avatar-ckpt-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("avatar.bpk");
    trained.save_checkpoint(&path).unwrap();
    let loaded = Avatar::load_checkpoint(&init, &cfg, &device(), &path).unwrap();
    assert_eq!(
        host(loaded.render(2, &cam, [0.5; 3], 0.3).unwrap().rgb),
        host(trained.render(2, &cam, [0.5; 3], 0.3).unwrap().rgb)
    );
    // Another layout (2 Gaussians per face) cannot take this record.
    let other = AvatarConfig {
        points_per_face: 2,
        ..small_config()
    };
    let e = Avatar::load_checkpoint(&init, &other, &device(), &path)
        .unwrap_err()
        .to_string();
    assert!(e.contains("avatar.bpk") && e.contains("record"), "{e}");
    let junk = dir.join("junk.bpk");
    std::fs::write(&junk, b"not a record").unwrap();
    let e = Avatar::load_checkpoint(&init, &cfg, &device(), &junk)
        .unwrap_err()
        .to_string();
    assert!(e.contains("junk.bpk"), "{e}");
    let e = Avatar::load_checkpoint(&init, &cfg, &device(), &dir.join("missing.bpk"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("missing.bpk"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn minimal_networks_without_latents_or_pose_code_still_render_and_train() {
    let cfg = AvatarConfig {
        latent_dims: 0,
        pose_code_dims: 0,
        deform_layers: 0,
        color_layers: 0,
        deform_frequencies: 0,
        ..small_config()
    };
    let av = Avatar::new(&init(true), &cfg, &device()).unwrap();
    assert!(av.embedding.is_none());
    assert_eq!(av.pose_projection().code_dims(), 0);
    assert!(av.group_ids(ParamGroup::Embedding).is_empty());
    let r = av.render(0, &front(), [0.0; 3], 0.5).unwrap();
    assert!(host(r.alpha).iter().any(|&a| a > 0.5));
    let reg = av.regularizers(0).unwrap();
    let loss = r.rgb.mean() + reg.laplacian + reg.normal + reg.collision + reg.distance;
    let mut grads = loss.backward();
    let groups = av.grouped_grads(&mut grads);
    let color = groups
        .iter()
        .find(|(g, _)| *g == ParamGroup::Color)
        .unwrap();
    assert!(!color.1.is_empty());
    let novel = av
        .render_pose(&training_sequence().frame(1).unwrap(), &front(), [0.0; 3])
        .unwrap();
    assert_eq!(novel.rgb.dims(), [32, 32, 3]);
}

/// The clothing's skinning is carried from the shaped rest body (the canonical space the
/// clothing sits on), not from the unshaped template: with a shear shape direction at β = 1,
/// each vertex of a garment made by pushing the shaped body 5% outward gets the weights of the
/// body vertex it came from, while the unshaped template would give many of them other weights.
#[test]
fn clothing_skinning_comes_from_the_shaped_rest_body() {
    let mut body = test_body();
    for i in 0..body.vertex_count() {
        let x = body.v_template[[i, 0]];
        body.shapedirs[[i, 0, 0]] = 0.0;
        body.shapedirs[[i, 1, 0]] = 0.6 * x; // y += β · 0.6 x: a shear
        body.shapedirs[[i, 2, 0]] = 0.0;
    }
    let base = training_sequence();
    let betas = vec![1.0];
    let poses = BodySequence::new(
        "poses.npz",
        None,
        betas.clone(),
        base.global_orient().to_owned(),
        base.joint_pose().to_owned(),
        Array2::zeros((base.frame_count(), 0)),
        base.transl().to_owned(),
    )
    .unwrap();
    let shaped = body.shaped(&betas).unwrap().template_mesh();
    let clothing = shaped
        .with_positions(shaped.positions.iter().map(|p| *p * 1.05).collect())
        .unwrap();
    let init = AvatarInit {
        body: body.clone(),
        poses,
        clothing: Some(clothing.clone()),
    };
    let av = Avatar::new(&init, &nearest_skinning_config(), &device()).unwrap();
    let skin = av.skinning.as_ref().unwrap();
    let w = host(skin.weights());
    for i in 0..clothing.vertex_count() {
        assert_eq!(skin.initial_nearest()[i] as usize, i, "vertex {i}'s source");
        assert_close(
            &w[3 * i..3 * i + 3],
            &body.weights.row(i).to_vec(),
            1e-6,
            "weights of the shaped body",
        );
    }
    // The unshaped template would have given other weights to a good part of the garment.
    let tree = PointTree::new(&body.template_mesh().positions).unwrap();
    let differ = clothing
        .positions
        .iter()
        .enumerate()
        .filter(|(i, p)| {
            let v = tree.nearest(**p).unwrap().index as usize;
            (0..3).any(|k| (body.weights[[v, k]] - body.weights[[*i, k]]).abs() > 1e-3)
        })
        .count();
    assert!(
        differ * 5 > clothing.vertex_count(),
        "the shear moves too few vertices to test anything: {differ}"
    );
}
