//! LPIPS-AlexNet and 3DGS-SSIM forward + backward at 256×256 (the trainer's per-iteration
//! losses), CPU ndarray autodiff backend; SSIM is the baseline in the same process.
//!
//! Run in the everyday profile (no release build of burn needed):
//! `cargo bench --profile dev --bench metrics` (optional args: image side, repetitions).
//! Also times LPIPS-VGG16 when `PICA_LPIPS_VGG16` names a converted vgg16.npz.

#![allow(deprecated)] // Device::ndarray()

use burn::tensor::{Device, Tensor, TensorData};
use pica::metrics::{self, Lpips};
use std::path::Path;
use std::time::Instant;

fn image(side: usize, seed: u64, device: &Device) -> Tensor<3> {
    let mut s = seed;
    let data: Vec<f32> = (0..side * side * 3)
        .map(|_| {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 40) as f32 / (1u64 << 24) as f32
        })
        .collect();
    Tensor::from_data(TensorData::new(data, [side, side, 3]), device)
}

/// Median seconds of `reps` runs of `f` after one warm-up run.
fn time(reps: usize, mut f: impl FnMut()) -> f64 {
    f();
    let mut t: Vec<f64> = (0..reps)
        .map(|_| {
            let start = Instant::now();
            f();
            start.elapsed().as_secs_f64()
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[reps / 2]
}

fn main() {
    let args: Vec<usize> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    let side = args.first().copied().unwrap_or(256);
    let reps = args.get(1).copied().unwrap_or(5).max(1);
    let ad = Device::ndarray().autodiff();
    let plain = Device::ndarray();
    let target = image(side, 1, &ad);
    let pred0 = image(side, 2, &ad);
    let fwd_bwd = |loss: &dyn Fn(Tensor<3>) -> Tensor<1>| {
        let pred = pred0.clone().require_grad();
        let grads = loss(pred.clone()).backward();
        let g = pred.grad(&grads).expect("gradient reaches pred");
        let _: f32 = g.sum().into_scalar();
    };

    let ssim_loss = |p: Tensor<3>| {
        metrics::ssim(p, target.clone())
            .unwrap()
            .neg()
            .add_scalar(1.0)
    };
    let t_ssim = time(reps, || fwd_bwd(&ssim_loss));
    let (tp, pp) = (image(side, 1, &plain), image(side, 2, &plain));
    let t_ssim_fwd = time(reps, || {
        let _: f32 = metrics::ssim(pp.clone(), tp.clone()).unwrap().into_scalar();
    });
    println!("{side}×{side}, median of {reps}, CPU ndarray");
    println!(
        "ssim (3DGS)      forward           {:8.1} ms",
        t_ssim_fwd * 1e3
    );
    println!(
        "ssim (3DGS)      forward+backward  {:8.1} ms   (baseline)",
        t_ssim * 1e3
    );

    let alex_path = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/lpips/alex.npz");
    let nets = [
        ("lpips-alex", Some(alex_path.to_string())),
        ("lpips-vgg16", std::env::var("PICA_LPIPS_VGG16").ok()),
    ];
    for (name, path) in nets {
        let Some(path) = path else { continue };
        let net = Lpips::load(Path::new(&path), &ad).expect("LPIPS weights load");
        let net_plain = Lpips::load(Path::new(&path), &plain).expect("LPIPS weights load");
        let t_fwd = time(reps, || {
            let _: f32 = net_plain
                .forward(pp.clone(), tp.clone())
                .unwrap()
                .into_scalar();
        });
        let loss = |p: Tensor<3>| net.forward(p, target.clone()).unwrap();
        let t = time(reps, || fwd_bwd(&loss));
        println!("{name:<16} forward           {:8.1} ms", t_fwd * 1e3);
        println!(
            "{name:<16} forward+backward  {:8.1} ms   ({:.2}× ssim)",
            t * 1e3,
            t / t_ssim
        );
    }
}
