//! One training iteration of the double-layer avatar at the demo's scale: the shipped MakeHuman
//! demo body and the skirt template, 13 Gaussians per face, a 256×256 view, CPU ndarray
//! autodiff backend. Reports the forward stages (deformation + LBS, Gaussians from the meshes,
//! colour MLP, rasterizer) and the backward pass, with the forward split's share of the whole.
//!
//! Run in the everyday profile: `cargo bench --profile dev --bench avatar` (arguments:
//! `[iterations] [points-per-face] [size]`).

#![allow(deprecated)] // Device::ndarray()

use burn::tensor::{Device, Tensor};
use glam::Vec3;
use ndarray::{Array2, Array3};
use pica::avatar::{Avatar, AvatarConfig, AvatarInit, RenderTimings};
use pica::body::{BodyModel, BodySequence};
use pica::capture::Camera;
use pica::geometry::read_obj;
use std::path::Path;
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with('-'))
        .collect();
    let arg =
        |i: usize, default: usize| args.get(i).and_then(|s| s.parse().ok()).unwrap_or(default);
    let iterations = arg(0, 3);
    let k = arg(1, 13);
    let size = arg(2, 256) as u32;

    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let body = BodyModel::load_npz(root.join("assets/body/makehuman-demo.npz")).expect("body");
    let skirt = read_obj(&root.join("assets/garments/skirt.obj"))
        .expect("skirt")
        .mesh;
    let j = body.joint_count();
    let t = 8;
    let poses = BodySequence::new(
        "bench",
        None,
        vec![0.0; body.num_betas()],
        Array2::zeros((t, 3)),
        Array3::from_shape_fn((t, j - 1, 3), |(f, jj, c)| {
            0.05 * ((f * 3 + jj * 7 + c) as f32).sin()
        }),
        Array2::zeros((t, body.num_expressions())),
        Array2::zeros((t, 3)),
    )
    .expect("poses");
    let (lo, hi) = body.template_mesh().bounds().expect("non-empty body");
    let centre = 0.5 * (lo + hi);
    let camera = Camera::look_at(
        centre + Vec3::new(0.0, 0.0, 2.6 * (hi.y - lo.y).max(0.5)),
        centre,
        Vec3::Y,
        0.45,
        size,
        size,
    )
    .expect("camera");
    let config = AvatarConfig {
        points_per_face: k,
        ..AvatarConfig::default()
    };
    let device = Device::ndarray().autodiff();
    let init = AvatarInit {
        body,
        poses,
        clothing: Some(skirt.clone()),
    };
    let t0 = Instant::now();
    let avatar = Avatar::new(&init, &config, &device).expect("avatar");
    let build = t0.elapsed().as_secs_f64();

    let mut sum = RenderTimings::default();
    let mut backward = 0.0;
    let mut total = 0.0;
    for i in 0..=iterations {
        let start = Instant::now();
        let (out, tm) = avatar
            .render_timed(i % t, &camera, [1.0; 3], 0.8)
            .expect("render");
        let loss = out.rgb.powi_scalar(2).mean() + out.label.mean();
        let b0 = Instant::now();
        let mut grads = loss.backward();
        let groups = avatar.grouped_grads(&mut grads);
        let b = b0.elapsed().as_secs_f64();
        assert!(groups.iter().any(|(_, g)| !g.is_empty()));
        if i == 0 {
            continue; // warm-up
        }
        sum.deform += tm.deform;
        sum.gaussians += tm.gaussians;
        sum.color += tm.color;
        sum.splat += tm.splat;
        backward += b;
        total += start.elapsed().as_secs_f64();
    }
    let n = iterations.max(1) as f64;
    let ms = |x: f64| 1e3 * x / n;
    let pct = |x: f64| 100.0 * x / total;
    println!(
        "avatar iteration: body {} faces + skirt {} faces, {k} Gaussians/face = {} Gaussians, \
         {size}×{size}, ndarray CPU autodiff (built in {:.2} s)",
        init.body.faces.len(),
        skirt.face_count(),
        avatar.gaussian_count(),
        build
    );
    for (name, v) in [
        ("deformation + LBS", sum.deform),
        ("Gaussians from meshes", sum.gaussians),
        ("colour MLP", sum.color),
        ("splat forward", sum.splat),
        ("backward + grouping", backward),
    ] {
        println!("  {name:<24}{:9.1} ms  {:5.1} %", ms(v), pct(v));
    }
    // The rasterizer's own backward: the same Gaussians as detached leaves.
    let g = avatar.frame_gaussians(0, &camera, 0.8).expect("gaussians");
    let leaf = |t: Tensor<2>| t.detach().require_grad();
    let leaves = pica::splat::Gaussians {
        means: leaf(g.means),
        quats: leaf(g.quats),
        scales: leaf(g.scales),
        opacities: g.opacities.detach().require_grad(),
        features: leaf(g.features),
    };
    let bg = Tensor::<1>::from_data([1.0f32, 1.0, 1.0, 0.0], &device);
    let out = pica::splat::render(&leaves, &camera, bg, pica::splat::RenderOptions::default())
        .expect("splat");
    let s0 = Instant::now();
    let grads = (out.features.powi_scalar(2).mean()).backward();
    let _ = leaves.means.grad(&grads).expect("grad").into_data();
    println!(
        "  {:<24}{:9.1} ms  (part of the backward above, measured alone)",
        "  of which splat",
        1e3 * s0.elapsed().as_secs_f64()
    );
    // Baseline in the same process: the colour MLP's three matrix products alone, at its size.
    let rows = avatar.gaussian_count();
    let (fin, hid) = (config.feature_dims + 3, config.color_hidden);
    let x = Tensor::<2>::ones([rows, fin], &device);
    let w1 = Tensor::<2>::ones([fin, hid], &device).mul_scalar(0.01);
    let w2 = Tensor::<2>::ones([hid, hid], &device).mul_scalar(0.01);
    let w3 = Tensor::<2>::ones([hid, 3], &device).mul_scalar(0.01);
    let m0 = Instant::now();
    let y = x.matmul(w1).matmul(w2).matmul(w3);
    let _ = y.into_data();
    println!(
        "  {:<24}{:9.1} ms  (baseline: the MLP's 3 matmuls, {rows}×{fin}→{hid}→{hid}→3)",
        "bare matmuls",
        1e3 * m0.elapsed().as_secs_f64()
    );
    let r0 = Instant::now();
    let reg = avatar.regularizers(0).expect("regularisers");
    let total_reg = reg.laplacian + reg.normal + reg.collision.clone() + reg.distance;
    let _ = total_reg.backward();
    println!(
        "  {:<24}{:9.1} ms  (forward + backward, not in the total; collision at init {:.3e})",
        "regularisers",
        1e3 * r0.elapsed().as_secs_f64(),
        reg.collision.into_scalar::<f32>()
    );
    println!(
        "  {:<24}{:9.1} ms  ({:.2} it/s)",
        "whole iteration",
        ms(total),
        n / total
    );
}
