//! Body model tests: LBS parity with the `smplx` package (fixtures from
//! `scripts/make_lbs_fixture.py`), Rodrigues and kinematic chain against closed forms,
//! finite-difference gradients, parameter loaders (Animatable Gaussians, AMASS), the Z-up
//! conversion, resampling, bad input and the `pica body pose` command.

#![allow(deprecated)] // Device::ndarray()

use burn::tensor::{Device, Tensor, TensorData};
use glam::DVec3;
use ndarray::{Array2, ArrayD, s};
use pica::body::{
    AmassMotion, BodyModel, BodyParams, BodySequence, BodyTensors, JointLayout, PoseBatch,
    Resampling, lbs, load_motion, load_smpl_params, rigid_transforms, rodrigues,
};
use pica::io::npz::{NpzArchive, NpzOut};
use std::path::{Path, PathBuf};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/body")
        .join(name)
}

fn dev() -> Device {
    Device::ndarray()
}

fn tmp_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("pica-body-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn vec_of<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().try_into_vec_as::<f32>().unwrap()
}

fn tensor<const D: usize>(a: &ArrayD<f32>, device: &Device) -> Tensor<D> {
    Tensor::from_data(
        TensorData::new(a.iter().copied().collect::<Vec<_>>(), a.shape().to_vec()),
        device,
    )
}

fn max_abs_diff(a: &[f32], b: impl IntoIterator<Item = f32>) -> f32 {
    let b: Vec<f32> = b.into_iter().collect();
    assert_eq!(a.len(), b.len(), "length mismatch");
    a.iter()
        .zip(&b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}

struct Cases {
    pose: ArrayD<f32>,
    betas: ArrayD<f32>,
    expression: ArrayD<f32>,
    transl: ArrayD<f32>,
    vertices: ArrayD<f32>,
    joints: ArrayD<f32>,
    rel_transforms: ArrayD<f32>,
    rot_mats: ArrayD<f32>,
}

fn load_cases(name: &str) -> Cases {
    let mut z = NpzArchive::open(fixture(name)).unwrap();
    Cases {
        pose: z.f32("pose").unwrap(),
        betas: z.f32("betas").unwrap(),
        expression: z.f32("expression").unwrap(),
        transl: z.f32("transl").unwrap(),
        vertices: z.f32("vertices").unwrap(),
        joints: z.f32("joints").unwrap(),
        rel_transforms: z.f32("rel_transforms").unwrap(),
        rot_mats: z.f32("rot_mats").unwrap(),
    }
}

fn case_batch(c: &Cases, device: &Device) -> PoseBatch {
    PoseBatch {
        pose: tensor(&c.pose, device),
        betas: Some(tensor(&c.betas, device)),
        expression: Some(tensor(&c.expression, device)),
        transl: tensor(&c.transl, device),
    }
}

fn check_parity(model_file: &str, cases_file: &str) {
    let model = BodyModel::load_npz(fixture(model_file)).unwrap();
    let c = load_cases(cases_file);
    let device = dev();
    let body = BodyTensors::new(&model, &device);
    let out = lbs(&body, &case_batch(&c, &device)).unwrap();
    let dv = max_abs_diff(&vec_of(out.vertices.clone()), c.vertices.iter().copied());
    let dj = max_abs_diff(&vec_of(out.joints.clone()), c.joints.iter().copied());
    let da = max_abs_diff(
        &vec_of(out.transforms.skinning.clone()),
        c.rel_transforms.iter().copied(),
    );
    assert!(
        dv < 1e-5,
        "{model_file}: vertices differ from smplx by {dv}"
    );
    assert!(dj < 1e-5, "{model_file}: joints differ from smplx by {dj}");
    assert!(
        da < 1e-5,
        "{model_file}: skinning transforms differ by {da}"
    );

    // The same frames through the typed parameters give the same result.
    let params: Vec<BodyParams> = (0..c.pose.shape()[0])
        .map(|b| BodyParams {
            pose: pica::body::Pose {
                global_orient: [c.pose[[b, 0, 0]], c.pose[[b, 0, 1]], c.pose[[b, 0, 2]]],
                joints: (1..c.pose.shape()[1])
                    .map(|j| [c.pose[[b, j, 0]], c.pose[[b, j, 1]], c.pose[[b, j, 2]]])
                    .collect(),
            },
            betas: c.betas.slice(s![b, ..]).to_vec(),
            expression: c.expression.slice(s![b, ..]).to_vec(),
            transl: [c.transl[[b, 0]], c.transl[[b, 1]], c.transl[[b, 2]]],
        })
        .collect();
    let out2 = lbs(&body, &PoseBatch::from_params(&params, &body).unwrap()).unwrap();
    let d2 = max_abs_diff(&vec_of(out2.vertices), c.vertices.iter().copied());
    assert!(d2 < 1e-5, "typed params path differs by {d2}");
    // Skinning the model's own v_posed with its weights reproduces the vertices.
    let re = out.skin(body.weights.clone(), out.v_posed.clone());
    let d3 = max_abs_diff(&vec_of(re), vec_of(out.vertices));
    assert!(d3 < 1e-6, "LbsOutput::skin disagrees with lbs by {d3}");
}

#[test]
fn lbs_matches_smplx_on_smplx_layout_model() {
    check_parity("tiny_smplx.npz", "tiny_smplx_cases.npz");
}

#[test]
fn lbs_matches_smplx_on_custom_tree_without_posedirs() {
    check_parity("tiny_custom.npz", "tiny_custom_cases.npz");
}

#[test]
fn smplx_layout_loads_with_v10_shape_split_and_sentinel_root() {
    let m = BodyModel::load_npz(fixture("tiny_smplx.npz")).unwrap();
    assert_eq!(m.joint_count(), 55);
    assert_eq!((m.num_betas(), m.num_expressions()), (10, 10));
    assert_eq!(m.parents[0], -1);
    assert_eq!(m.parents[22], 15); // jaw hangs off the head
    assert!(m.posedirs.is_some());
}

#[test]
fn rodrigues_matches_fixture_rotations_and_closed_forms() {
    let device = dev();
    let c = load_cases("tiny_smplx_cases.npz");
    let n = c.pose.shape()[0] * c.pose.shape()[1];
    let aa = c.pose.clone().into_shape_with_order(vec![n, 3]).unwrap();
    let r = vec_of(rodrigues(tensor(&aa, &device)));
    let d = max_abs_diff(&r, c.rot_mats.iter().copied());
    assert!(d < 2e-6, "rodrigues vs smplx batch_rodrigues: {d}");

    let h = std::f32::consts::FRAC_PI_2;
    let input = Tensor::<2>::from_floats(
        [
            [h, 0.0, 0.0],
            [0.0, h, 0.0],
            [0.0, 0.0, h],
            [0.0, 0.0, 0.0],
            [1e-4, 0.0, 0.0],
        ],
        &device,
    );
    let r = vec_of(rodrigues(input));
    #[rustfmt::skip]
    let expected: [[f32; 9]; 5] = [
        [1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 1.0, 0.0], // Rx(90°)
        [0.0, 0.0, 1.0, 0.0, 1.0, 0.0, -1.0, 0.0, 0.0], // Ry(90°)
        [0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0], // Rz(90°)
        [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],  // zero vector → I
        [1.0, 0.0, 0.0, 0.0, 1.0, -1e-4, 0.0, 1e-4, 1.0], // I + [θ]× for small θ
    ];
    for (k, e) in expected.iter().enumerate() {
        let d = max_abs_diff(&r[9 * k..9 * k + 9], e.iter().copied());
        assert!(d < 1e-6, "case {k}: {:?} vs {e:?}", &r[9 * k..9 * k + 9]);
    }
    // The zero vector gives exactly the identity (smplx's +1e-8 keeps K at 0).
    assert_eq!(&r[27..36], &[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]);
}

#[test]
fn kinematic_chain_matches_hand_computed_transforms() {
    let device = dev();
    // Three joints on the x axis: 0 at origin, 1 at (1,0,0), 2 at (2,0,0); parents [-1, 0, 1].
    // Root rotated 90° about y, joint 1 rotated 90° about z, joint 2 unrotated.
    let h = std::f32::consts::FRAC_PI_2;
    let aa = Tensor::<2>::from_floats([[0.0, h, 0.0], [0.0, 0.0, h], [0.0, 0.0, 0.0]], &device);
    let rot = rodrigues(aa).reshape([1, 3, 3, 3]);
    let joints = Tensor::<3>::from_floats(
        [[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]]],
        &device,
    );
    let t = rigid_transforms(rot, joints, &[-1, 0, 1]);
    // Hand computation: Ry = [[0,0,1],[0,1,0],[-1,0,0]], Rz = [[0,-1,0],[1,0,0],[0,0,1]].
    // G0 = [Ry | 0]; G1 = G0·[Rz | (1,0,0)] = [Ry·Rz | Ry·(1,0,0)] = [Ry·Rz | (0,0,-1)];
    // G2 = G1·[I | (1,0,0)] → translation (0,0,-1) + Ry·Rz·(1,0,0) = (0,0,-1) + (0,1,0).
    let pj = vec_of(t.posed_joints.clone());
    let d = max_abs_diff(&pj, [0.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 1.0, -1.0]);
    assert!(d < 1e-6, "posed joints {pj:?}");
    #[rustfmt::skip]
    let g1: [f32; 16] = [
        0.0, 0.0, 1.0, 0.0,
        1.0, 0.0, 0.0, 0.0,
        0.0, 1.0, 0.0, -1.0,
        0.0, 0.0, 0.0, 1.0,
    ]; // Ry·Rz = [[0,0,1],[1,0,0],[0,1,0]]
    let w = vec_of(t.world.clone());
    assert!(max_abs_diff(&w[16..32], g1) < 1e-6, "G1 = {:?}", &w[16..32]);
    // A_2 = G2·[I | −J2]: the rest point J2 + (0,0,1) maps to posed J2 + R2·(0,0,1).
    let a = vec_of(t.skinning.clone());
    let a2 = &a[32..48];
    let p = [2.0f32, 0.0, 1.0];
    let mapped: Vec<f32> = (0..3)
        .map(|r| a2[4 * r] * p[0] + a2[4 * r + 1] * p[1] + a2[4 * r + 2] * p[2] + a2[4 * r + 3])
        .collect();
    // R2 = Ry·Rz, R2·(0,0,1) = (1,0,0); posed J2 = (0,1,−1) → (1,1,−1).
    assert!(max_abs_diff(&mapped, [1.0, 1.0, -1.0]) < 1e-6, "{mapped:?}");
    // Root skinning transform with J0 = 0 is just [Ry | 0].
    assert!(
        max_abs_diff(
            &a[0..16],
            [
                0., 0., 1., 0., 0., 1., 0., 0., -1., 0., 0., 0., 0., 0., 0., 1.
            ]
        ) < 1e-6
    );
}

#[test]
fn depth_batched_chain_equals_the_per_joint_loop() {
    use pica::body::kinematics::{local_transforms, world_transforms_per_joint};
    let device = dev();
    for name in ["tiny_smplx", "tiny_custom"] {
        let model = BodyModel::load_npz(fixture(&format!("{name}.npz"))).unwrap();
        let c = load_cases(&format!("{name}_cases.npz"));
        let [b, j] = [c.pose.shape()[0], c.pose.shape()[1]];
        let rot: Tensor<4> = tensor(&c.rot_mats, &device);
        let joints = Tensor::<3>::random([b, j, 3], burn::tensor::Distribution::Default, &device);
        let local = local_transforms(rot, joints, &model.parents);
        let a = vec_of(pica::body::world_transforms_by_depth(
            local.clone(),
            &model.parents,
        ));
        let s = vec_of(world_transforms_per_joint(local, &model.parents));
        assert!(max_abs_diff(&a, s) < 1e-5, "{name}");
    }
}

#[test]
fn relative_transforms_carry_the_canonical_pose_to_the_live_pose() {
    // tiny_custom has no pose correctives, so a vertex skinned by one joint k satisfies
    // x_live = (A_live,k · A_cano,k⁻¹) x_cano exactly.
    let mut model = BodyModel::load_npz(fixture("tiny_custom.npz")).unwrap();
    let j = model.joint_count();
    for v in 0..model.vertex_count() {
        let k = v % j;
        for c in 0..j {
            model.weights[[v, c]] = if c == k { 1.0 } else { 0.0 };
        }
    }
    let device = dev();
    let body = BodyTensors::new(&model, &device);
    let cano = BodyParams {
        pose: pica::body::Pose::da_pose(j),
        ..BodyParams::rest(j)
    };
    let c = load_cases("tiny_custom_cases.npz");
    let mut live = BodyParams::rest(j);
    live.pose.global_orient = [c.pose[[2, 0, 0]], c.pose[[2, 0, 1]], c.pose[[2, 0, 2]]];
    live.pose.joints = (1..j)
        .map(|k| [c.pose[[2, k, 0]], c.pose[[2, k, 1]], c.pose[[2, k, 2]]])
        .collect();
    let oc = lbs(&body, &PoseBatch::from_params(&[cano], &body).unwrap()).unwrap();
    let ol = lbs(&body, &PoseBatch::from_params(&[live], &body).unwrap()).unwrap();
    let rel = vec_of(ol.transforms.relative_to(&oc.transforms)); // (1, J, 4, 4)
    let xc = vec_of(oc.vertices);
    let xl = vec_of(ol.vertices);
    for v in 0..model.vertex_count() {
        let m = &rel[16 * (v % j)..16 * (v % j) + 16];
        let p = &xc[3 * v..3 * v + 3];
        let mapped: Vec<f32> = (0..3)
            .map(|r| m[4 * r] * p[0] + m[4 * r + 1] * p[1] + m[4 * r + 2] * p[2] + m[4 * r + 3])
            .collect();
        assert!(
            max_abs_diff(&mapped, xl[3 * v..3 * v + 3].iter().copied()) < 1e-5,
            "vertex {v}"
        );
    }
    // The Da pose really differs from the rest pose at the hips only.
    let da = pica::body::Pose::da_pose(55);
    assert!((da.joints[0][2] - 25f32.to_radians()).abs() < 1e-7 && da.joints[1][2] < 0.0);
    assert!(da.joints[2..].iter().all(|r| *r == [0.0; 3]));
}

#[test]
fn rest_pose_returns_the_template() {
    let model = BodyModel::load_npz(fixture("tiny_smplx.npz")).unwrap();
    let device = dev();
    let body = BodyTensors::new(&model, &device);
    let out = lbs(&body, &PoseBatch::rest(2, &body)).unwrap();
    let v = vec_of(out.vertices);
    let t: Vec<f32> = model.v_template.iter().copied().collect();
    assert!(max_abs_diff(&v[..t.len()], t.iter().copied()) < 1e-6);
    assert!(max_abs_diff(&v[t.len()..], t.iter().copied()) < 1e-6);
    let j = vec_of(out.joints);
    let rest = model.rest_joints();
    assert!(max_abs_diff(&j[..rest.len()], rest.iter().copied()) < 1e-5);
}

/// A fixed scalar of the lbs outputs: Σ c_v · v + Σ d_j · j with deterministic weights.
fn scalar_of(body: &BodyTensors, batch: &PoseBatch) -> Tensor<1> {
    let out = lbs(body, batch).unwrap();
    let [b, v, _] = out.vertices.dims();
    let [_, j, _] = out.joints.dims();
    let device = body.device();
    let cw: Vec<f32> = (0..b * v * 3)
        .map(|i| ((i * 37 % 11) as f32 - 5.0) / 5.0)
        .collect();
    let dw: Vec<f32> = (0..b * j * 3)
        .map(|i| ((i * 13 % 7) as f32 - 3.0) / 3.0)
        .collect();
    let cw = Tensor::<3>::from_data(TensorData::new(cw, [b, v, 3]), &device);
    let dw = Tensor::<3>::from_data(TensorData::new(dw, [b, j, 3]), &device);
    (out.vertices * cw).sum() + (out.joints * dw).sum()
}

/// Central differences of `f` at `x` for a few entries, compared with `grad`.
fn check_fd(name: &str, x: &[f32], grad: &[f32], f: impl Fn(&[f32]) -> f32, eps: f32) {
    let n = x.len();
    let picks: Vec<usize> = (0..8).map(|k| (k * 7919 + 3) % n).collect();
    let scale = grad.iter().fold(1.0f32, |m, g| m.max(g.abs()));
    for &i in &picks {
        let mut xp = x.to_vec();
        xp[i] += eps;
        let mut xm = x.to_vec();
        xm[i] -= eps;
        let fd = (f(&xp) - f(&xm)) / (2.0 * eps);
        let err = (fd - grad[i]).abs();
        assert!(
            err <= 3e-3 * scale,
            "{name}[{i}]: autodiff {} vs finite difference {fd} (scale {scale})",
            grad[i]
        );
    }
}

#[test]
fn lbs_gradients_match_finite_differences() {
    let model = BodyModel::load_npz(fixture("tiny_smplx.npz")).unwrap();
    let c = load_cases("tiny_smplx_cases.npz");
    // Frame 2 (typical angles) and frame 4 only, to keep it quick.
    let pick = |a: &ArrayD<f32>| a.select(ndarray::Axis(0), &[2, 4]);
    let (pose, betas, expr, transl) = (
        pick(&c.pose),
        pick(&c.betas),
        pick(&c.expression),
        pick(&c.transl),
    );
    let ad = dev().autodiff();
    let mut body = BodyTensors::new(&model, &ad);
    body.weights = body.weights.require_grad();
    let batch = PoseBatch {
        pose: tensor::<3>(&pose, &ad).require_grad(),
        betas: Some(tensor::<2>(&betas, &ad).require_grad()),
        expression: Some(tensor::<2>(&expr, &ad)),
        transl: tensor::<2>(&transl, &ad).require_grad(),
    };
    let grads = scalar_of(&body, &batch).backward();
    let g_pose = vec_of(batch.pose.grad(&grads).unwrap());
    let g_betas = vec_of(batch.betas.as_ref().unwrap().grad(&grads).unwrap());
    let g_transl = vec_of(batch.transl.grad(&grads).unwrap());
    let g_w = vec_of(body.weights.grad(&grads).unwrap());

    // Plain (non-autodiff) evaluation for the finite differences.
    let cpu = dev();
    let body0 = BodyTensors::new(&model, &cpu);
    let base = |p: &ArrayD<f32>, b: &ArrayD<f32>, t: &ArrayD<f32>, w: Option<&[f32]>| -> f32 {
        let mut bt = body0.clone();
        if let Some(w) = w {
            bt.weights = Tensor::from_data(
                TensorData::new(w.to_vec(), [model.vertex_count(), 55]),
                &cpu,
            );
        }
        let batch = PoseBatch {
            pose: tensor(p, &cpu),
            betas: Some(tensor(b, &cpu)),
            expression: Some(tensor(&expr, &cpu)),
            transl: tensor(t, &cpu),
        };
        vec_of(scalar_of(&bt, &batch))[0]
    };
    let with = |a: &ArrayD<f32>, x: &[f32]| {
        ArrayD::from_shape_vec(a.shape().to_vec(), x.to_vec()).unwrap()
    };
    let flat = |a: &ArrayD<f32>| a.iter().copied().collect::<Vec<f32>>();
    check_fd(
        "pose",
        &flat(&pose),
        &g_pose,
        |x| base(&with(&pose, x), &betas, &transl, None),
        1e-2,
    );
    check_fd(
        "betas",
        &flat(&betas),
        &g_betas,
        |x| base(&pose, &with(&betas, x), &transl, None),
        1e-2,
    );
    check_fd(
        "transl",
        &flat(&transl),
        &g_transl,
        |x| base(&pose, &betas, &with(&transl, x), None),
        1e-2,
    );
    let w0: Vec<f32> = model.weights.iter().copied().collect();
    check_fd(
        "weights",
        &w0,
        &g_w,
        |x| base(&pose, &betas, &transl, Some(x)),
        1e-2,
    );
    // Translation enters linearly: its gradient is the per-frame sum of the output weights.
    assert!(g_transl.iter().any(|g| g.abs() > 1e-3));
}

#[test]
fn model_round_trips_through_npz() {
    let m = BodyModel::load_npz(fixture("tiny_custom.npz")).unwrap();
    let dir = tmp_dir("roundtrip");
    let p = dir.join("m.npz");
    m.save_npz(&p).unwrap();
    let m2 = BodyModel::load_npz(&p).unwrap();
    assert_eq!(m.v_template, m2.v_template);
    assert_eq!(m.shapedirs, m2.shapedirs);
    assert_eq!(m.exprdirs, m2.exprdirs);
    assert_eq!(m.parents, m2.parents);
    assert_eq!(m.faces, m2.faces);
    assert_eq!(m.weights, m2.weights);
}

// ---------------------------------------------------------------------------------------------
// Loaders

fn random(shape: &[usize], seed: u64, scale: f32) -> ArrayD<f32> {
    let mut s = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    ArrayD::from_shape_fn(shape.to_vec(), |_| {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((s >> 33) as f32 / (1u64 << 31) as f32 - 0.5) * 2.0 * scale
    })
}

fn write_npz(path: &Path, arrays: &[(&str, ArrayD<f32>)]) {
    let mut out = NpzOut::create(path).unwrap();
    for (name, a) in arrays {
        out.add(name, a).unwrap();
    }
    out.finish().unwrap();
}

fn ag_arrays(n: usize) -> Vec<(&'static str, ArrayD<f32>)> {
    vec![
        ("betas", random(&[1, 10], 1, 1.0)),
        ("global_orient", random(&[n, 3], 2, 1.0)),
        ("transl", random(&[n, 3], 3, 0.5)),
        ("body_pose", random(&[n, 63], 4, 0.5)),
        ("jaw_pose", random(&[n, 3], 5, 0.3)),
        ("expression", random(&[n, 10], 6, 1.0)),
        ("left_hand_pose", random(&[n, 45], 7, 0.5)),
        ("right_hand_pose", random(&[n, 45], 8, 0.5)),
    ]
}

#[test]
fn smpl_params_loader_places_every_part_at_its_smplx_joint() {
    let dir = tmp_dir("ag");
    let p = dir.join("smpl_params.npz");
    let arrays = ag_arrays(4);
    write_npz(&p, &arrays);
    let model = BodyModel::load_npz(fixture("tiny_smplx.npz")).unwrap();
    let seq = load_smpl_params(&p).unwrap().for_model(&model).unwrap();
    assert_eq!(seq.frame_count(), 4);
    assert_eq!(seq.layout(), JointLayout::SmplX);
    let get = |name: &str| arrays.iter().find(|(n, _)| *n == name).unwrap().1.clone();
    let f = seq.frame(3).unwrap();
    let go = get("global_orient");
    assert_eq!(f.pose.global_orient, [go[[3, 0]], go[[3, 1]], go[[3, 2]]]);
    let bp = get("body_pose");
    assert_eq!(f.pose.joints[0], [bp[[3, 0]], bp[[3, 1]], bp[[3, 2]]]); // joint 1 (left hip)
    assert_eq!(f.pose.joints[20], [bp[[3, 60]], bp[[3, 61]], bp[[3, 62]]]); // joint 21
    let jaw = get("jaw_pose");
    assert_eq!(f.pose.joints[21], [jaw[[3, 0]], jaw[[3, 1]], jaw[[3, 2]]]); // joint 22
    assert_eq!(f.pose.joints[22], [0.0; 3]); // left eye absent → zero
    let lh = get("left_hand_pose");
    assert_eq!(f.pose.joints[23], [0.0; 3]); // right eye absent → zero
    assert_eq!(f.pose.joints[24], [lh[[3, 0]], lh[[3, 1]], lh[[3, 2]]]); // joint 25
    let rh = get("right_hand_pose");
    assert_eq!(f.pose.joints[53], [rh[[3, 42]], rh[[3, 43]], rh[[3, 44]]]); // joint 54
    let b = get("betas");
    assert_eq!(f.betas, b.iter().copied().collect::<Vec<_>>());
    assert_eq!(f.expression, get("expression").slice(s![3, ..]).to_vec());
    let tr = get("transl");
    assert_eq!(f.transl, [tr[[3, 0]], tr[[3, 1]], tr[[3, 2]]]);
    assert_eq!(seq.fps(), None);
}

fn amass_arrays(
    t: usize,
    width: usize,
    fps_key: &str,
    fps: f32,
) -> Vec<(&'static str, ArrayD<f32>)> {
    let key: &'static str = if fps_key == "mocap_framerate" {
        "mocap_framerate"
    } else {
        "mocap_frame_rate"
    };
    vec![
        ("poses", random(&[t, width], 11, 0.6)),
        ("trans", random(&[t, 3], 12, 1.0)),
        ("betas", random(&[16], 13, 1.0)),
        (key, ArrayD::from_elem(vec![], fps)),
    ]
}

/// Posed vertices (B, V, 3) of every frame of `seq` on `model`.
fn pose_all(model: &BodyModel, seq: &BodySequence) -> Vec<f32> {
    let device = dev();
    let body = BodyTensors::new(model, &device);
    let batch = PoseBatch::from_params(&seq.frames(), &body).unwrap();
    vec_of(lbs(&body, &batch).unwrap().vertices)
}

#[test]
fn amass_smplh_is_strided_to_30fps_and_rotated_to_y_up_exactly() {
    let dir = tmp_dir("amass-h");
    let p = dir.join("walk_poses.npz");
    write_npz(&p, &amass_arrays(9, 156, "mocap_framerate", 120.0));
    let model = BodyModel::load_npz(fixture("tiny_smplx.npz")).unwrap();
    let motion = AmassMotion::load(&p).unwrap();
    assert_eq!(motion.raw.layout(), JointLayout::SmplH);
    assert_eq!(motion.raw.fps(), Some(120.0));
    let seq = motion.to_sequence(&model, 30.0).unwrap();
    assert_eq!(seq.frame_count(), 3); // frames 0, 4, 8
    assert_eq!(seq.fps(), Some(30.0));
    assert_eq!(seq.joint_count(), 55);

    // Layout: SMPL-H hands land on SMPL-X joints 25.., jaw/eyes are zero.
    let raw = motion.raw.frame(4).unwrap();
    let f = seq.frame(1).unwrap();
    assert_eq!(f.pose.joints[..21], raw.pose.joints[..21]);
    assert_eq!(&f.pose.joints[21..24], &[[0.0; 3]; 3]);
    assert_eq!(f.pose.joints[24..], raw.pose.joints[21..]);

    // Z-up → Y-up keeps the body identical up to the rotation: v' = R v for every vertex.
    let unrotated = motion
        .raw
        .for_model(&model)
        .unwrap()
        .resample(30.0)
        .unwrap();
    let v = pose_all(&model, &unrotated);
    let v_up = pose_all(&model, &seq);
    let r = pica::body::rotation::z_up_to_y_up();
    let rv: Vec<f32> = v
        .chunks(3)
        .flat_map(|p| {
            (r * DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64))
                .to_array()
                .map(|x| x as f32)
        })
        .collect();
    let d = max_abs_diff(&v_up, rv);
    assert!(d < 1e-5, "rotated sequence differs from R·v by {d}");
    // And the naive conversion (rotating trans alone) would not: J0 matters.
    let j0 = DVec3::from_array(model.shaped_joint(0, unrotated.betas(), &[]));
    assert!(
        (r * j0 - j0).length() > 1e-2,
        "test needs a root joint off the rotation axis"
    );
    // Z-up "up" (+z) becomes +y.
    assert_eq!(r * DVec3::Z, DVec3::Y);
}

#[test]
fn amass_smplx_at_50fps_is_slerp_resampled() {
    let dir = tmp_dir("amass-x");
    let p = dir.join("dance_stageii.npz");
    let t_in = 11;
    // Every joint turns about its own fixed axis with angle 0.1·i at frame i, translation is
    // linear: interpolation at 30 fps must give angle 0.1·u and trans at u = k·50/30 exactly.
    let axes = random(&[55, 3], 21, 1.0);
    let mut poses = ArrayD::zeros(vec![t_in, 165]);
    let mut trans = ArrayD::zeros(vec![t_in, 3]);
    for i in 0..t_in {
        for j in 0..55 {
            let a = DVec3::new(
                axes[[j, 0]] as f64,
                axes[[j, 1]] as f64,
                axes[[j, 2]] as f64,
            )
            .normalize();
            for c in 0..3 {
                poses[[i, 3 * j + c]] = (a[c] * 0.1 * i as f64) as f32;
            }
        }
        for c in 0..3 {
            trans[[i, c]] = 0.05 * i as f32 * (c as f32 + 1.0);
        }
    }
    write_npz(
        &p,
        &[
            ("poses", poses.clone()),
            ("trans", trans.clone()),
            ("betas", random(&[16], 3, 1.0)),
            ("mocap_frame_rate", ArrayD::from_elem(vec![], 50.0)),
        ],
    );
    assert_eq!(
        Resampling::plan(50.0, 30.0),
        Resampling::Interpolate {
            source_fps: 50.0,
            target_fps: 30.0
        }
    );
    assert_eq!(Resampling::plan(120.0, 30.0), Resampling::Stride(4));
    assert_eq!(Resampling::plan(60.0, 30.0), Resampling::Stride(2));
    assert_eq!(Resampling::plan(30.0, 30.0), Resampling::Stride(1));
    let motion = AmassMotion::load(&p).unwrap();
    assert_eq!(motion.raw.layout(), JointLayout::SmplX);
    let seq = motion.raw.resample(30.0).unwrap();
    assert_eq!(seq.frame_count(), 7); // 0.2 s → frames at 0, 1/30, …, 6/30
    for k in 0..7 {
        let u = k as f64 * 50.0 / 30.0;
        let f = seq.frame(k).unwrap();
        for j in [1usize, 20, 40] {
            let a = DVec3::new(
                axes[[j, 0]] as f64,
                axes[[j, 1]] as f64,
                axes[[j, 2]] as f64,
            )
            .normalize();
            let want = a * 0.1 * u;
            let got = DVec3::from_array(f.pose.joints[j - 1].map(f64::from));
            assert!(
                (got - want).length() < 1e-5,
                "frame {k} joint {j}: {got} vs {want}"
            );
        }
        for c in 0..3 {
            let want = 0.05 * u * (c as f64 + 1.0);
            assert!((f.transl[c] as f64 - want).abs() < 1e-5);
        }
    }
}

#[test]
fn load_motion_detects_both_formats() {
    let dir = tmp_dir("detect");
    let model = BodyModel::load_npz(fixture("tiny_smplx.npz")).unwrap();
    let a = dir.join("a.npz");
    write_npz(&a, &amass_arrays(8, 156, "mocap_framerate", 60.0));
    assert_eq!(load_motion(&a, &model).unwrap().frame_count(), 4);
    let g = dir.join("smpl_params.npz");
    write_npz(&g, &ag_arrays(3));
    assert_eq!(load_motion(&g, &model).unwrap().frame_count(), 3);
}

#[test]
fn pica_motion_file_round_trips_for_any_joint_tree() {
    let dir = tmp_dir("pica-motion");
    let model = BodyModel::load_npz(fixture("tiny_custom.npz")).unwrap();
    let seq = BodySequence::new(
        "memory",
        Some(30.0),
        vec![0.5, -0.25, 1.0],
        random(&[4, 3], 31, 1.0).into_dimensionality().unwrap(),
        random(&[4, 5, 3], 32, 1.0).into_dimensionality().unwrap(),
        random(&[4, 2], 33, 1.0).into_dimensionality().unwrap(),
        random(&[4, 3], 34, 1.0).into_dimensionality().unwrap(),
    )
    .unwrap();
    assert_eq!(seq.layout(), JointLayout::Custom(6));
    let p = dir.join("motion.npz");
    seq.save_npz(&p).unwrap();
    let back = load_motion(&p, &model).unwrap();
    assert_eq!(back.fps(), Some(30.0));
    assert_eq!(back.frames(), seq.frames());
    // Batching a range of frames equals batching the frames one by one.
    let device = dev();
    let body = BodyTensors::new(&model, &device);
    let all = vec_of(
        lbs(
            &body,
            &PoseBatch::from_sequence(&back, 1..3, &body).unwrap(),
        )
        .unwrap()
        .vertices,
    );
    let f2 = vec_of(
        lbs(
            &body,
            &PoseBatch::from_params(&[back.frame(2).unwrap()], &body).unwrap(),
        )
        .unwrap()
        .vertices,
    );
    assert!(max_abs_diff(&all[all.len() / 2..], f2) < 1e-6);
    let e = err_text(PoseBatch::from_sequence(&back, 3..5, &body));
    assert!(e.contains("motion.npz") && e.contains("found 4"), "{e}");
}

/// A 52-joint (SMPL-H-sized) model with no shape, expression or pose-corrective spaces.
fn smplh_sized_model() -> BodyModel {
    let (v, j) = (8, 52);
    let parents: Vec<i32> = (0..j as i32)
        .map(|k| if k == 0 { -1 } else { (k - 1) / 3 })
        .collect();
    let mut weights = Array2::<f32>::zeros((v, j));
    let mut jreg = Array2::<f32>::zeros((j, v));
    for i in 0..v {
        weights[[i, (i * 7) % j]] = 0.5;
        weights[[i, (i * 11 + 3) % j]] += 0.5;
    }
    for k in 0..j {
        jreg[[k, k % v]] = 1.0;
    }
    BodyModel {
        v_template: random(&[v, 3], 41, 1.0).into_dimensionality().unwrap(),
        faces: vec![[0, 1, 2], [2, 3, 4]],
        shapedirs: ndarray::Array3::zeros((v, 3, 0)),
        exprdirs: ndarray::Array3::zeros((v, 3, 0)),
        posedirs: None,
        j_regressor: jreg,
        weights,
        parents,
        joint_names: Vec::new(),
    }
}

#[test]
fn smplx_motion_drives_a_52_joint_model_without_face_joints() {
    let dir = tmp_dir("smplx-to-h");
    let model = smplh_sized_model();
    model.validate(Path::new("memory")).unwrap();
    let p = dir.join("x.npz");
    write_npz(&p, &amass_arrays(3, 165, "mocap_frame_rate", 30.0));
    let motion = AmassMotion::load(&p).unwrap();
    let raw = motion.raw.frame(2).unwrap();
    let seq = motion.to_sequence(&model, 30.0).unwrap();
    assert_eq!((seq.frame_count(), seq.joint_count()), (3, 52));
    assert!(
        seq.betas().is_empty(),
        "betas are cut to the model's 0 shape directions"
    );
    let f = seq.frame(2).unwrap();
    assert_eq!(f.pose.joints[..21], raw.pose.joints[..21]); // body
    assert_eq!(f.pose.joints[21..], raw.pose.joints[24..]); // hands follow the body directly
    // Rest pose of a model without blend shapes is its template.
    let device = dev();
    let body = BodyTensors::new(&model, &device);
    let out = lbs(&body, &PoseBatch::rest(1, &body)).unwrap();
    assert!(max_abs_diff(&vec_of(out.vertices), model.v_template.iter().copied()) < 1e-6);
    // And a posed frame runs (no shape tensors involved) and moves the body.
    let posed = lbs(&body, &PoseBatch::from_params(&[f], &body).unwrap()).unwrap();
    assert!(max_abs_diff(&vec_of(posed.vertices), model.v_template.iter().copied()) > 1e-3);
}

#[test]
fn coefficients_are_cut_or_zero_padded_to_the_model() {
    use pica::body::params::fit_len;
    assert_eq!(fit_len(&[1.0, 2.0], 4, "betas"), vec![1.0, 2.0, 0.0, 0.0]);
    assert_eq!(fit_len(&[1.0, 2.0, 3.0], 2, "betas"), vec![1.0, 2.0]);
    assert!(fit_len(&[1.0], 0, "betas").is_empty());
}

fn shipped_test_body() -> BodyModel {
    BodyModel::load_npz(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/body/makehuman-test.npz"),
    )
    .unwrap()
}

/// World rotations of the 22 SMPL body joints of frame `f` (independent of the retargeter).
fn smpl_world_rotations(f: &BodyParams) -> Vec<glam::DQuat> {
    use pica::body::retarget::SMPL_BODY_PARENTS;
    let mut q = Vec::with_capacity(22);
    for (s, &parent) in SMPL_BODY_PARENTS.iter().enumerate() {
        let aa = if s == 0 {
            f.pose.global_orient
        } else {
            f.pose.joints[s - 1]
        };
        let local = glam::DQuat::from_scaled_axis(DVec3::from_array(aa.map(f64::from)));
        let world = if parent < 0 {
            local
        } else {
            q[parent as usize] * local
        };
        q.push(world);
    }
    q
}

#[test]
fn retargeted_bones_point_where_the_smpl_bones_point() {
    use pica::body::retarget::{SMPL_PELVIS, source_bone_direction};
    let model = shipped_test_body();
    let retarget = pica::body::Retarget::to_model(&model).unwrap();
    // An SMPL-X motion (Y-up, as from smpl_params.npz) with typical joint angles.
    let n = 3;
    let src = BodySequence::new(
        "memory",
        Some(30.0),
        vec![],
        random(&[n, 3], 51, 1.5).into_dimensionality().unwrap(),
        random(&[n, 54, 3], 52, 0.7).into_dimensionality().unwrap(),
        Array2::zeros((n, 0)),
        random(&[n, 3], 53, 1.0).into_dimensionality().unwrap(),
    )
    .unwrap();
    let seq = retarget.apply(&src).unwrap().for_model(&model).unwrap();
    let device = dev();
    let body = BodyTensors::new(&model, &device);
    let out = lbs(&body, &PoseBatch::from_sequence(&seq, 0..n, &body).unwrap()).unwrap();
    let pj = vec_of(out.joints);
    let j = model.joint_count();
    let joint = |t: usize, k: usize| {
        DVec3::new(
            pj[3 * (t * j + k)] as f64,
            pj[3 * (t * j + k) + 1] as f64,
            pj[3 * (t * j + k) + 2] as f64,
        )
    };
    let rest = model.rest_joints();
    let mut checked = 0;
    for t in 0..n {
        let q = smpl_world_rotations(&src.frame(t).unwrap());
        for k in 1..j {
            let Some(s) = retarget.source_joint(k) else {
                continue;
            };
            let Some(b) = source_bone_direction(s) else {
                continue;
            };
            let children: Vec<usize> = (0..j).filter(|&c| model.parents[c] == k as i32).collect();
            if children.is_empty() {
                continue;
            }
            let rest_mean: DVec3 = children
                .iter()
                .map(|&c| {
                    DVec3::new(
                        rest[[c, 0]] as f64,
                        rest[[c, 1]] as f64,
                        rest[[c, 2]] as f64,
                    )
                })
                .sum::<DVec3>()
                / children.len() as f64;
            let rest_k = DVec3::new(
                rest[[k, 0]] as f64,
                rest[[k, 1]] as f64,
                rest[[k, 2]] as f64,
            );
            if (rest_mean - rest_k).length() < 0.04 {
                continue; // too short to carry a direction (keeps the parent's alignment)
            }
            let posed_mean =
                children.iter().map(|&c| joint(t, c)).sum::<DVec3>() / children.len() as f64;
            let got = (posed_mean - joint(t, k)).normalize();
            let want = q[s] * DVec3::from_array(b);
            assert!(
                (got - want).length() < 1e-4,
                "frame {t} joint {}: {got} vs {want}",
                model.joint_names[k]
            );
            checked += 1;
        }
        // The root follows the SMPL pelvis: posed pelvis = transl + J0_smpl.
        let tr = src.frame(t).unwrap().transl;
        let want = DVec3::from_array(tr.map(f64::from)) + DVec3::from_array(SMPL_PELVIS);
        assert!((joint(t, 0) - want).length() < 1e-5);
    }
    assert!(checked >= 3 * 14, "only {checked} bones checked");

    // At the SMPL rest (T-) pose the A-posed MakeHuman arms become horizontal.
    let rest_seq = retarget
        .apply(&BodySequence::from_params("memory", &BodyParams::rest(55)).unwrap())
        .unwrap()
        .for_model(&model)
        .unwrap();
    let out = lbs(
        &body,
        &PoseBatch::from_sequence(&rest_seq, 0..1, &body).unwrap(),
    )
    .unwrap();
    let pj = vec_of(out.joints);
    let p = |k: usize| DVec3::new(pj[3 * k] as f64, pj[3 * k + 1] as f64, pj[3 * k + 2] as f64);
    let name = |n: &str| model.joint_names.iter().position(|x| x == n).unwrap();
    let upper_arm = (p(name("LeftForeArm")) - p(name("LeftArm"))).normalize();
    assert!(
        upper_arm.dot(DVec3::X) > 0.999,
        "left upper arm {upper_arm}"
    );
    let fore_arm = (p(name("RightHand")) - p(name("RightForeArm"))).normalize();
    assert!(fore_arm.dot(-DVec3::X) > 0.999, "right forearm {fore_arm}");
}

#[test]
fn pose_command_drives_the_shipped_body_with_amass_and_smpl_params() {
    let dir = tmp_dir("cli-shipped");
    let model_path = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/body/makehuman-test.npz");
    let amass = dir.join("amass.npz");
    write_npz(&amass, &amass_arrays(8, 156, "mocap_framerate", 120.0));
    let ag = dir.join("smpl_params.npz");
    write_npz(&ag, &ag_arrays(2));
    let model = shipped_test_body();
    for (params, frame) in [(&amass, "1"), (&ag, "1")] {
        let out = dir.join("posed.obj");
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_pica"))
            .args(["body", "pose", "--frame", frame])
            .arg("--model")
            .arg(&model_path)
            .arg("--params")
            .arg(params)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let got = read_obj_vertices(&out);
        assert_eq!(got.len(), 3 * model.vertex_count());
        let seq = load_motion(params, &model).unwrap();
        let all = pose_all(&model, &seq);
        let nv = 3 * model.vertex_count();
        assert!(max_abs_diff(&got, all[nv..2 * nv].iter().copied()) < 1e-5);
        // Posed, not the template.
        assert!(max_abs_diff(&got, model.v_template.iter().copied()) > 0.05);
    }
}

// ---------------------------------------------------------------------------------------------
// Bad input: clear errors naming the file and field, never a panic.

fn err_text<T: std::fmt::Debug>(r: pica::Result<T>) -> String {
    r.expect_err("expected an error").to_string()
}

#[test]
fn bad_model_files_give_clear_errors() {
    let dir = tmp_dir("badmodel");
    // Truncated archive.
    let bytes = std::fs::read(fixture("tiny_custom.npz")).unwrap();
    let t = dir.join("truncated.npz");
    std::fs::write(&t, &bytes[..bytes.len() / 2]).unwrap();
    let e = err_text(BodyModel::load_npz(&t));
    assert!(e.contains("truncated.npz") && e.contains("archive"), "{e}");
    // Missing array.
    let m = BodyModel::load_npz(fixture("tiny_custom.npz")).unwrap();
    let miss = dir.join("missing.npz");
    let mut out = NpzOut::create(&miss).unwrap();
    out.add("v_template", &m.v_template).unwrap();
    out.add("f", &Array2::<i64>::zeros((1, 3))).unwrap();
    out.finish().unwrap();
    let e = err_text(BodyModel::load_npz(&miss));
    assert!(
        e.contains("missing.npz") && e.contains("kintree_table"),
        "{e}"
    );
    // Wrong shape: weights with one joint too few.
    let ws = dir.join("shape.npz");
    let mut bad = m.clone();
    bad.weights = bad.weights.slice(s![.., ..5]).to_owned();
    let mut out = NpzOut::create(&ws).unwrap();
    out.add("v_template", &bad.v_template).unwrap();
    out.add(
        "f",
        &Array2::from_shape_fn((bad.faces.len(), 3), |(i, k)| bad.faces[i][k] as i64),
    )
    .unwrap();
    out.add("J_regressor", &bad.j_regressor).unwrap();
    out.add("weights", &bad.weights).unwrap();
    out.add(
        "kintree_table",
        &Array2::from_shape_fn((2, 6), |(r, k)| {
            if r == 0 {
                bad.parents[k] as i64
            } else {
                k as i64
            }
        }),
    )
    .unwrap();
    out.finish().unwrap();
    let e = err_text(BodyModel::load_npz(&ws));
    assert!(e.contains("shape.npz") && e.contains("weights"), "{e}");
    // NaN in the template.
    let nan = dir.join("nan.npz");
    let mut vt = m.v_template.clone();
    vt[[3, 1]] = f32::NAN;
    let mut out = NpzOut::create(&nan).unwrap();
    out.add("v_template", &vt).unwrap();
    out.finish().unwrap();
    let e = err_text(BodyModel::load_npz(&nan));
    assert!(
        e.contains("nan.npz") && e.contains("v_template") && e.contains("finite"),
        "{e}"
    );
}

#[test]
fn bad_parameter_files_give_clear_errors() {
    let dir = tmp_dir("badparams");
    let model = BodyModel::load_npz(fixture("tiny_smplx.npz")).unwrap();
    let custom = BodyModel::load_npz(fixture("tiny_custom.npz")).unwrap();

    // Truncated parameter file.
    let good = dir.join("good.npz");
    write_npz(&good, &ag_arrays(3));
    let bytes = std::fs::read(&good).unwrap();
    let t = dir.join("cut.npz");
    std::fs::write(&t, &bytes[..bytes.len() - 40]).unwrap();
    let e = err_text(load_motion(&t, &model));
    assert!(e.contains("cut.npz"), "{e}");

    // Missing array.
    let mut arrays = ag_arrays(3);
    arrays.retain(|(n, _)| *n != "transl");
    let p = dir.join("no_transl.npz");
    write_npz(&p, &arrays);
    let e = err_text(load_motion(&p, &model));
    assert!(e.contains("no_transl.npz") && e.contains("transl"), "{e}");

    // Wrong shape.
    let mut arrays = ag_arrays(3);
    arrays
        .iter_mut()
        .find(|(n, _)| *n == "body_pose")
        .unwrap()
        .1 = random(&[3, 60], 1, 1.0);
    let p = dir.join("short_body.npz");
    write_npz(&p, &arrays);
    let e = err_text(load_smpl_params(&p));
    assert!(
        e.contains("short_body.npz") && e.contains("body_pose") && e.contains("63"),
        "{e}"
    );

    // Row-count mismatch between arrays.
    let mut arrays = ag_arrays(3);
    arrays.iter_mut().find(|(n, _)| *n == "transl").unwrap().1 = random(&[2, 3], 1, 1.0);
    let p = dir.join("rows.npz");
    write_npz(&p, &arrays);
    let e = err_text(load_smpl_params(&p));
    assert!(e.contains("rows.npz") && e.contains("transl"), "{e}");

    // NaN.
    let mut arrays = ag_arrays(3);
    arrays
        .iter_mut()
        .find(|(n, _)| *n == "global_orient")
        .unwrap()
        .1[[1, 2]] = f32::NAN;
    let p = dir.join("nan.npz");
    write_npz(&p, &arrays);
    let e = err_text(load_motion(&p, &model));
    assert!(
        e.contains("nan.npz") && e.contains("global_orient") && e.contains("finite"),
        "{e}"
    );

    // Frame out of range.
    let seq = load_motion(&good, &model).unwrap();
    let e = err_text(seq.frame(3));
    assert!(
        e.contains("good.npz") && e.contains("0..3") && e.contains("found 3"),
        "{e}"
    );

    // Joint-count mismatch between params (SMPL-X, 55) and a 6-joint model.
    let e = err_text(load_motion(&good, &custom));
    assert!(
        e.contains("good.npz") && e.contains("6 joints") && e.contains("55"),
        "{e}"
    );

    // AMASS: wrong pose width, missing frame rate.
    let p = dir.join("amass_bad.npz");
    write_npz(&p, &amass_arrays(4, 150, "mocap_framerate", 120.0));
    let e = err_text(AmassMotion::load(&p));
    assert!(
        e.contains("amass_bad.npz") && e.contains("poses") && e.contains("156"),
        "{e}"
    );
    let mut arrays = amass_arrays(4, 156, "mocap_framerate", 120.0);
    arrays.retain(|(n, _)| *n != "mocap_framerate");
    let p = dir.join("amass_nofps.npz");
    write_npz(&p, &arrays);
    let e = err_text(load_motion(&p, &model));
    assert!(
        e.contains("amass_nofps.npz") && e.contains("mocap_frame"),
        "{e}"
    );

    // Neither format.
    let p = dir.join("other.npz");
    write_npz(&p, &[("foo", random(&[2], 1, 1.0))]);
    let e = err_text(load_motion(&p, &model));
    assert!(e.contains("other.npz") && e.contains("foo"), "{e}");

    // In-memory pose with the wrong joint count.
    let device = dev();
    let body = BodyTensors::new(&custom, &device);
    let e = err_text(PoseBatch::from_params(&[BodyParams::rest(55)], &body));
    assert!(e.contains("55") && e.contains("6"), "{e}");
}

// ---------------------------------------------------------------------------------------------
// `pica body pose`

fn read_obj_vertices(path: &Path) -> Vec<f32> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .filter_map(|l| l.strip_prefix("v "))
        .flat_map(|l| {
            l.split_whitespace()
                .map(|x| x.parse::<f32>().unwrap())
                .collect::<Vec<_>>()
        })
        .collect()
}

#[test]
fn pose_command_writes_the_posed_obj() {
    let dir = tmp_dir("cli");
    let model_path = fixture("tiny_smplx.npz");
    let model = BodyModel::load_npz(&model_path).unwrap();
    let params = dir.join("smpl_params.npz");
    write_npz(&params, &ag_arrays(3));
    let out = dir.join("posed.obj");
    let run = |args: &[&std::ffi::OsStr]| {
        std::process::Command::new(env!("CARGO_BIN_EXE_pica"))
            .args(args)
            .output()
            .unwrap()
    };
    let o = run(&[
        "body".as_ref(),
        "pose".as_ref(),
        "--model".as_ref(),
        model_path.as_os_str(),
        "--params".as_ref(),
        params.as_os_str(),
        "--frame".as_ref(),
        "2".as_ref(),
        "--out".as_ref(),
        out.as_os_str(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let got = read_obj_vertices(&out);
    let seq = load_motion(&params, &model).unwrap();
    let all = pose_all(&model, &seq);
    let nv = model.vertex_count() * 3;
    assert!(max_abs_diff(&got, all[2 * nv..3 * nv].iter().copied()) < 1e-5);
    let faces = std::fs::read_to_string(&out)
        .unwrap()
        .lines()
        .filter(|l| l.starts_with("f "))
        .count();
    assert_eq!(faces, model.faces.len());

    // Rest pose without --params is the template.
    let rest = dir.join("rest.obj");
    let o = run(&[
        "body".as_ref(),
        "pose".as_ref(),
        "--model".as_ref(),
        model_path.as_os_str(),
        "--out".as_ref(),
        rest.as_os_str(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(max_abs_diff(&read_obj_vertices(&rest), model.v_template.iter().copied()) < 1e-5);

    // Frame out of range: non-zero exit, one-line cause naming the file, no output written.
    let bad = dir.join("bad.obj");
    let o = run(&[
        "body".as_ref(),
        "pose".as_ref(),
        "--model".as_ref(),
        model_path.as_os_str(),
        "--params".as_ref(),
        params.as_os_str(),
        "--frame".as_ref(),
        "7".as_ref(),
        "--out".as_ref(),
        bad.as_os_str(),
    ]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("smpl_params.npz") && err.contains("frame"),
        "{err}"
    );
    assert!(!bad.exists());
}

/// Posed joints `[t][k]` of every frame of `seq` on `model` (pica's LBS).
fn posed_joints(model: &BodyModel, seq: &BodySequence) -> Vec<Vec<DVec3>> {
    let device = dev();
    let body = BodyTensors::new(model, &device);
    let n = seq.frame_count();
    let out = lbs(&body, &PoseBatch::from_sequence(seq, 0..n, &body).unwrap()).unwrap();
    let pj = vec_of(out.joints);
    let j = model.joint_count();
    (0..n)
        .map(|t| {
            (0..j)
                .map(|k| {
                    let i = 3 * (t * j + k);
                    DVec3::new(pj[i] as f64, pj[i + 1] as f64, pj[i + 2] as f64)
                })
                .collect()
        })
        .collect()
}

#[test]
fn retargeted_amass_motions_stand_on_the_targets_floor() {
    let model = shipped_test_body();
    let retarget = pica::body::Retarget::to_model(&model).unwrap();
    let feet: Vec<usize> = ["LeftFoot", "RightFoot", "LeftToeBase", "RightToeBase"]
        .iter()
        .map(|n| model.joint_names.iter().position(|x| x == n).unwrap())
        .collect();
    let rest = model.rest_joints();
    let rest_low = feet
        .iter()
        .map(|&k| rest[[k, 1]] as f64)
        .fold(f64::INFINITY, f64::min);
    let lowest = |joints: &[Vec<DVec3>]| {
        joints
            .iter()
            .flat_map(|f| feet.iter().map(|&k| f[k].y))
            .fold(f64::INFINITY, f64::min)
    };
    // `ground` on a retargeted SMPL motion: one vertical shift, the rest kept, the lowest foot
    // joint (LBS, computed independently of the grounding's own kinematics) at its rest height.
    let n = 4;
    let src = BodySequence::new(
        "memory",
        Some(30.0),
        vec![],
        random(&[n, 3], 61, 0.4).into_dimensionality().unwrap(),
        random(&[n, 54, 3], 62, 0.4).into_dimensionality().unwrap(),
        Array2::zeros((n, 0)),
        random(&[n, 3], 63, 1.0).into_dimensionality().unwrap(),
    )
    .unwrap();
    let moved = retarget.apply(&src).unwrap();
    let grounded = retarget.ground(&moved).unwrap();
    assert_eq!(grounded.global_orient(), moved.global_orient());
    assert_eq!(grounded.joint_pose(), moved.joint_pose());
    let lift = grounded.transl()[[0, 1]] - moved.transl()[[0, 1]];
    assert!(
        lift.abs() > 1e-3,
        "the random root path needed a lift, got {lift}"
    );
    for t in 0..n {
        assert_eq!(grounded.transl()[[t, 0]], moved.transl()[[t, 0]]);
        assert_eq!(grounded.transl()[[t, 2]], moved.transl()[[t, 2]]);
        let d = grounded.transl()[[t, 1]] - moved.transl()[[t, 1]];
        assert!((d - lift).abs() < 1e-6, "frame {t}: {d} vs {lift}");
    }
    let joints = posed_joints(&model, &grounded.for_model(&model).unwrap());
    assert!(
        (lowest(&joints) - rest_low).abs() < 1e-4,
        "{} vs {rest_low}",
        lowest(&joints)
    );
    // An AMASS file loaded for the shipped body is grounded the same way.
    let dir = tmp_dir("amass-ground");
    let amass = dir.join("amass.npz");
    write_npz(&amass, &amass_arrays(8, 156, "mocap_framerate", 120.0));
    let seq = load_motion(&amass, &model).unwrap();
    let joints = posed_joints(&model, &seq);
    assert!(
        (lowest(&joints) - rest_low).abs() < 1e-4,
        "{} vs {rest_low}",
        lowest(&joints)
    );
    // A motion for another skeleton is refused, naming it.
    let e = retarget.ground(&src).unwrap_err().to_string();
    assert!(e.contains("memory") && e.contains("joints"), "{e}");
}
