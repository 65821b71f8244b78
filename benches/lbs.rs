//! LBS throughput on an SMPL-X-sized random model (10 475 vertices, 55 joints, 10 betas,
//! 10 expressions, full pose correctives), CPU ndarray backend.
//!
//! Run in the everyday profile (no release build of burn needed):
//! `cargo bench --profile dev --bench lbs`. Reports per-frame times and, as the baseline in
//! the same process, the ratio of batched evaluation to one call per frame.

#![allow(deprecated)] // Device::ndarray()

use burn::tensor::{Device, Tensor};
use ndarray::{Array2, Array3};
use pica::body::{BodyModel, BodyTensors, PoseBatch, kinematics, lbs};
use std::time::Instant;

fn lcg(seed: &mut u64) -> f32 {
    *seed = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    (*seed >> 40) as f32 / (1u64 << 24) as f32 - 0.5
}

/// The SMPL-X kinematic tree: body 22, jaw and eyes on the head, 15 joints per hand.
fn smplx_parents() -> Vec<i32> {
    let mut p = vec![
        -1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 15, 15, 15,
    ];
    for (wrist, first) in [(20, 25), (21, 40)] {
        for finger in 0..5 {
            let base = first + 3 * finger;
            p.extend([wrist, base, base + 1]);
        }
    }
    p
}

fn random_model(v: usize) -> BodyModel {
    let j = 55;
    let mut s = 7u64;
    let parents = smplx_parents();
    let mut weights = Array2::<f32>::zeros((v, j));
    for i in 0..v {
        for k in 0..4 {
            weights[[i, (i * 7 + k * 13) % j]] += 0.25;
        }
    }
    let mut jreg = Array2::<f32>::zeros((j, v));
    for k in 0..j {
        for t in 0..8 {
            jreg[[k, (k * 191 + t * 37) % v]] = 0.125;
        }
    }
    BodyModel {
        v_template: Array2::from_shape_fn((v, 3), |_| lcg(&mut s)),
        faces: (0..v as u32 - 2).map(|i| [i, i + 1, i + 2]).collect(),
        shapedirs: Array3::from_shape_fn((v, 3, 10), |_| 0.01 * lcg(&mut s)),
        exprdirs: Array3::from_shape_fn((v, 3, 10), |_| 0.01 * lcg(&mut s)),
        posedirs: Some(Array3::from_shape_fn((v, 3, 9 * (j - 1)), |_| {
            0.001 * lcg(&mut s)
        })),
        j_regressor: jreg,
        weights,
        parents,
        joint_names: Vec::new(),
    }
}

fn random_batch(body: &BodyTensors, b: usize, device: &Device) -> PoseBatch {
    let mut batch = PoseBatch::rest(b, body);
    batch.pose = Tensor::random(
        [b, body.joint_count(), 3],
        burn::tensor::Distribution::Uniform(-0.5, 0.5),
        device,
    );
    batch
}

fn time<F: FnMut()>(reps: usize, mut f: F) -> f64 {
    f(); // warm-up
    let t = Instant::now();
    for _ in 0..reps {
        f();
    }
    t.elapsed().as_secs_f64() / reps as f64
}

fn main() {
    let device = Device::ndarray();
    let model = random_model(10_475);
    let body = BodyTensors::new(&model, &device);
    let b = 30;
    let batch = random_batch(&body, b, &device);
    let one = random_batch(&body, 1, &device);
    let sync = |t: Tensor<3>| {
        let _ = t.into_data();
    };
    let t_batched = time(3, || sync(lbs(&body, &batch).unwrap().vertices));
    let t_single = time(5, || sync(lbs(&body, &one).unwrap().vertices));

    let ad = device.clone().autodiff();
    let body_ad = BodyTensors::new(&model, &ad);
    let mut batch_ad = random_batch(&body_ad, b, &ad);
    batch_ad.pose = batch_ad.pose.require_grad();
    let t_backward = time(2, || {
        let out = lbs(&body_ad, &batch_ad).unwrap();
        let g = out.vertices.sum().backward();
        let _ = batch_ad.pose.grad(&g).unwrap().into_data();
    });

    println!("lbs, V=10475 J=55 (SMPL-X size), ndarray CPU");
    println!("  1 frame                  {:8.2} ms", 1e3 * t_single);
    println!(
        "  {b} frames batched        {:8.2} ms  ({:.2} ms/frame)",
        1e3 * t_batched,
        1e3 * t_batched / b as f64
    );
    println!(
        "  {b} frames fwd+bwd (pose)  {:8.2} ms  ({:.2}x forward)",
        1e3 * t_backward,
        t_backward / t_batched
    );
    println!(
        "  batching speed-up vs {b} single-frame calls: {:.2}x",
        t_single * b as f64 / t_batched
    );

    // A small body (the shipped test-size MakeHuman body has ~1.5k vertices), one frame,
    // forward + backward, as a training loop calls it; and the kinematic chain alone.
    let small = random_model(1_500);
    let body_s = BodyTensors::new(&small, &ad);
    let mut one_ad = random_batch(&body_s, 1, &ad);
    one_ad.pose = one_ad.pose.require_grad();
    let t_small = time(10, || {
        let out = lbs(&body_s, &one_ad).unwrap();
        let g = out.vertices.sum().backward();
        let _ = one_ad.pose.grad(&g).unwrap().into_data();
    });
    let joints = Tensor::<3>::random([1, 55, 3], burn::tensor::Distribution::Default, &ad);
    let chain = |by_depth: bool| {
        let rot =
            pica::body::rodrigues(one_ad.pose.clone().reshape([55, 3])).reshape([1, 55, 3, 3]);
        let local = kinematics::local_transforms(rot, joints.clone(), body_s.parents());
        let g = if by_depth {
            kinematics::world_transforms_by_depth(local, body_s.parents())
        } else {
            kinematics::world_transforms_per_joint(local, body_s.parents())
        };
        let grads = g.sum().backward();
        let _ = one_ad.pose.grad(&grads).unwrap().into_data();
    };
    let t_chain = time(10, || chain(true));
    let t_chain_seq = time(10, || chain(false));
    println!("lbs, V=1500 J=55, 1 frame, autodiff");
    println!("  fwd+bwd (pose)           {:8.2} ms", 1e3 * t_small);
    println!(
        "  kinematic chain fwd+bwd  {:8.2} ms by depth, {:.2} ms per joint (baseline): {:.1}x",
        1e3 * t_chain,
        1e3 * t_chain_seq,
        t_chain_seq / t_chain
    );
}
