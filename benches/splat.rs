//! Rasterizer benchmark: forward and forward+backward through the Burn op (ndarray autodiff
//! device, as training uses it) and through the raw CPU path, for 2k / 20k / 200k Gaussians at
//! 256×192 and 512×512, with the number of tile intersections per pixel, then a per-stage
//! breakdown for 20k at 256×192. Besides wall time it reports the process CPU time per run
//! (user + system over all threads, from `/proc/self/stat`): on a machine shared with other
//! jobs, wall time is inflated while CPU time stays close to the work done.
//!
//! Run: `cargo bench --bench splat` (release profile), or quicker to build:
//! `cargo bench --bench splat --profile dev` (our crate at opt-level 2, deps at 1).
//! `SPLAT_BENCH_SIZES=2000,20000` limits the sizes; `SPLAT_BENCH_REPS` sets repetitions.
//!
//! Measured 2026-12-13 on the project's 2-core machine, `--profile dev`, 5 reps, while other jobs
//! kept the load average at 10–13 (so wall times are inflated several-fold; CPU time is the
//! figure to compare). ms as wall / CPU (both threads):
//!
//! | N | image | isect/px | CPU-path fwd | CPU-path fwd+bwd | op fwd | op fwd+bwd (L1 loss) |
//! |---|---|---|---|---|---|---|
//! | 2k | 256×192 | 0.11 | 8.7 / 4 | 24 / 14 | 9.7 / 6 | 29 / 14 |
//! | 20k | 256×192 | 1.11 | 70 / 34 | 180 / 90 | 82 / 38 | 245 / 108 |
//! | 200k | 256×192 | 11.1 | 470 / 214 | 921 / 356 | 579 / 230 | 1100 / 436 |
//! | 2k | 512×512 | 0.05 | 61 / 22 | 126 / 54 | 56 / 24 | 184 / 76 |
//! | 20k | 512×512 | 0.50 | 425 / 152 | 1064 / 430 | 663 / 198 | 1640 / 508 |
//! | 200k | 512×512 | 4.97 | 1538 / 470 | 3325 / 1082 | 1588 / 530 | 3458 / 1090 |
//!
//! Stages for 20k at 256×192 (CPU ms): project 2, tile bins + sort 2, pack 2, rasterize
//! forward 28, rasterize backward 44.
//!
//! Before/after the raster loop work of branch `splat-speed` (hoisted per-record constants,
//! per-row slices, register accumulation in the backward, floor/ceil without libm calls, a
//! per-pixel `σ > σmax` skip before `exp`; bit-identical output), same command, back to back,
//! 2026-12-13, `--profile dev`, 7 reps, load average ≈ 6 (wall ≈ CPU: about one core free), ms
//! wall / CPU:
//!
//! | N | image | CPU-path fwd old → new | CPU-path fwd+bwd old → new | op fwd+bwd old → new |
//! |---|---|---|---|---|
//! | 2k | 256×192 | 8.4 / 4.3 → 5.3 / 4.3 | 14.4 / 14.3 → 13.1 / 11.4 | 17.0 / 17.1 → 14.6 / 12.9 |
//! | 20k | 256×192 | 46.0 / 40.0 → 30.2 / 28.6 | 100.0 / 98.6 → 78.0 / 72.9 | 101.0 / 94.3 → 87.5 / 81.4 |
//! | 2k | 512×512 | 19.5 / 18.6 → 17.5 / 17.1 | 45.1 / 52.9 → 44.1 / 44.3 | 92.8 / 87.1 → 70.5 / 70.0 |
//! | 20k | 512×512 | 187 / 176 → 143 / 133 | 429 / 414 → 384 / 374 | 470 / 440 → 405 / 403 |
//!
//! Stages for 20k at 256×192 in that run (wall / CPU ms), old → new: rasterize forward
//! 38.3 / 37.1 → 33.6 / 32.9, rasterize backward 54.5 / 52.9 → 46.2 / 47.1.
//!
//! Release profile (`cargo bench --bench splat`), 2026-12-13 session 3, idle machine, 9 reps, ms
//! wall / CPU:
//!
//! | N | image | isect/px | CPU-path fwd | CPU-path fwd+bwd | op fwd | op fwd+bwd (L1 loss) |
//! |---|---|---|---|---|---|---|
//! | 2k | 256×192 | 0.11 | 2.1 / 4.4 | 6.0 / 11.1 | 3.3 / 4.4 | 6.5 / 11.1 |
//! | 20k | 256×192 | 1.11 | 18.6 / 35.6 | 37.0 / 70.0 | 19.1 / 31.1 | 42.6 / 68.9 |
//! | 200k | 256×192 | 11.1 | 82.2 / 134 | 195 / 313 | 126 / 172 | 205 / 312 |
//! | 2k | 512×512 | 0.05 | 11.2 / 17.8 | 22.3 / 42.2 | 11.8 / 17.8 | 27.5 / 43.3 |
//! | 20k | 512×512 | 0.50 | 63.1 / 114 | 170 / 322 | 65.5 / 116 | 171 / 320 |
//! | 200k | 512×512 | 4.97 | 213 / 383 | 541 / 993 | 247 / 394 | 640 / 1071 |
//!
//! Stages for 20k at 256×192 (wall / CPU ms): project 0.8 / 2.2, tile bins + sort 1.7 / 1.1,
//! pack 0.8 / 1.1, rasterize forward 15.1 / 28.9, rasterize backward 18.7 / 37.8. Repeats of
//! the 20k 256×192 row minutes later on the same idle machine: CPU-path fwd+bwd 35.5, 48.3,
//! 52.2, 53.4 ms (CPU 67–94 ms): the machine's speed drifts by about a third.
//!
//! Session 4: the raster loops in 8-wide AVX2 lane groups (`CpuSimd::Auto`; the stage rows
//! "…, scalar" run `CpuSimd::Off` in the same binary). Release, idle, 9 reps, ms wall / CPU:
//!
//! | N | image | isect/px | CPU-path fwd | CPU-path fwd+bwd | op fwd | op fwd+bwd (L1 loss) |
//! |---|---|---|---|---|---|---|
//! | 2k | 256×192 | 0.11 | 1.5 / 3.3 | 4.2 / 6.7 | 3.7 / 2.2 | 6.3 / 8.9 |
//! | 20k | 256×192 | 1.11 | 10.4 / 18.9 | 25.5 / 45.6 | 13.2 / 21.1 | 35.7 / 50.0 |
//! | 200k | 256×192 | 11.1 | 51.8 / 77.8 | 127 / 200 | 72.9 / 107 | 144 / 206 |
//! | 2k | 512×512 | 0.05 | 5.1 / 8.9 | 11.8 / 20.0 | 6.1 / 8.9 | 16.8 / 25.6 |
//! | 20k | 512×512 | 0.50 | 29.6 / 53.3 | 75.7 / 142 | 31.8 / 54.4 | 90.8 / 151 |
//! | 200k | 512×512 | 4.97 | 103 / 161 | 245 / 404 | 138 / 208 | 281 / 434 |
//!
//! Stages, 20k at 256×192: rasterize forward 6.8 (scalar 14.4), backward 10.9 (scalar 19.3).
//! The session-3 binary and this one alternated 3× back to back, 20k 256×192 fwd+bwd: CPU path
//! 39.7–40.3 → 27.3–28.1 ms, op 42.3–46.1 → 29.5–30.0 ms.
#![allow(deprecated)] // Device::ndarray

use burn::tensor::{Device, Tensor, TensorData};
use glam::Vec3;
use pica::capture::Camera;
use pica::splat::cpu::{
    self, CameraParams, CpuSimd, RasterMode, Scene, Shape, TileGrid, bins, project, raster,
};
use pica::splat::{Gaussians, RenderOptions, render};
use std::time::{Duration, Instant};

/// A deterministic scene: Gaussians in a 1.6 × 2 × 1 m box 3 m in front of the camera, log-uniform
/// scales 4–40 mm (a few pixels on screen, like an avatar's surface splats), opacities 0.1–1.
struct Data {
    means: Vec<f32>,
    quats: Vec<f32>,
    scales: Vec<f32>,
    opacities: Vec<f32>,
    features: Vec<f32>,
    background: Vec<f32>,
}

fn scene(n: usize) -> Data {
    let mut state = 0x1234_5678_9abc_def1u64;
    let mut next = move || {
        state ^= state >> 12;
        state ^= state << 25;
        state ^= state >> 27;
        ((state.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 40) as f32) / (1u64 << 24) as f32
    };
    let mut d = Data {
        means: Vec::with_capacity(3 * n),
        quats: Vec::with_capacity(4 * n),
        scales: Vec::with_capacity(3 * n),
        opacities: Vec::with_capacity(n),
        features: Vec::with_capacity(3 * n),
        background: vec![0.0, 0.0, 0.0],
    };
    for _ in 0..n {
        d.means.extend([
            (next() - 0.5) * 1.6,
            (next() - 0.5) * 2.0,
            (next() - 0.5) * 1.0,
        ]);
        d.quats
            .extend([next() - 0.5, next() - 0.5, next() - 0.5, next() - 0.5]);
        for _ in 0..3 {
            d.scales.push((0.004f32.ln() + next() * (10f32).ln()).exp());
        }
        d.opacities.push(0.1 + 0.9 * next());
        d.features.extend([next(), next(), next()]);
    }
    d
}

fn camera(width: u32, height: u32) -> Camera {
    Camera::look_at(
        Vec3::new(0.0, 0.0, -3.0),
        Vec3::ZERO,
        Vec3::new(0.0, -1.0, 0.0),
        0.75,
        width,
        height,
    )
    .expect("valid camera")
}

/// Process CPU time (user + system, all threads) in seconds, or NaN off Linux.
fn cpu_seconds() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let fields: Vec<&str> = stat
        .rsplit_once(')')
        .map(|(_, rest)| rest.split_whitespace().collect())
        .unwrap_or_default();
    let tick = |i: usize| fields.get(i).and_then(|v| v.parse::<f64>().ok());
    match (tick(11), tick(12)) {
        (Some(u), Some(s)) => (u + s) / 100.0, // clock ticks (USER_HZ = 100)
        _ => f64::NAN,
    }
}

/// Median wall milliseconds and mean CPU milliseconds per run of `f` (after a warm-up run).
fn time(reps: usize, mut f: impl FnMut()) -> (f64, f64) {
    f();
    let cpu0 = cpu_seconds();
    let mut walls: Vec<Duration> = (0..reps)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed()
        })
        .collect();
    let cpu = (cpu_seconds() - cpu0) * 1e3 / reps as f64;
    walls.sort();
    (walls[walls.len() / 2].as_secs_f64() * 1e3, cpu)
}

fn fmt((wall, cpu): (f64, f64)) -> String {
    format!("{wall:7.1} /{cpu:7.1}")
}

fn main() {
    let sizes: Vec<usize> = std::env::var("SPLAT_BENCH_SIZES")
        .ok()
        .map(|s| s.split(',').filter_map(|v| v.trim().parse().ok()).collect())
        .unwrap_or_else(|| vec![2_000, 20_000, 200_000]);
    let reps: usize = std::env::var("SPLAT_BENCH_REPS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(7);
    println!(
        "splat benchmark, {} rayon threads, median of {reps} runs",
        rayon::current_num_threads()
    );
    println!("times in ms as wall / CPU (all threads)");
    println!(
        "{:>7} {:>8} {:>8} {:>8} | {:>15} {:>15} | {:>15} {:>15}",
        "N", "image", "isects", "isect/px", "cpu-path fwd", "cpu-path f+b", "op fwd", "op f+b"
    );
    let opts = RenderOptions::default();
    for &(w, h) in &[(256u32, 192u32), (512, 512)] {
        for &n in &sizes {
            let d = scene(n);
            let cam = camera(w, h);
            let params = CameraParams::<f32>::from_camera(&cam);
            let s = Scene {
                means: &d.means,
                shape: Shape::QuatScale {
                    quats: &d.quats,
                    scales: &d.scales,
                },
                opacities: &d.opacities,
                features: &d.features,
                channels: 3,
                background: &d.background,
            };
            let probe = cpu::forward(&s, &params, opts);
            let isects = probe.bins.num_intersections();
            let v: Vec<f32> = (0..probe.rendered.len())
                .map(|i| ((i * 7919) % 13) as f32 / 13.0 - 0.5)
                .collect();
            let cpu_fwd = time(reps, || {
                std::hint::black_box(cpu::forward(&s, &params, opts));
            });
            let cpu_fb = time(reps, || {
                let f = cpu::forward(&s, &params, opts);
                std::hint::black_box(cpu::backward(&s, &params, opts, f.view(), &v));
            });

            let device = Device::ndarray().autodiff();
            let t2 = |v: &[f32], c: usize| {
                Tensor::<2>::from_data(TensorData::new(v.to_vec(), [n, c]), &device)
            };
            let g = Gaussians {
                means: t2(&d.means, 3).require_grad(),
                quats: t2(&d.quats, 4).require_grad(),
                scales: t2(&d.scales, 3).require_grad(),
                opacities: Tensor::<1>::from_data(
                    TensorData::new(d.opacities.clone(), [n]),
                    &device,
                )
                .require_grad(),
                features: t2(&d.features, 3).require_grad(),
            };
            let bg = Tensor::<1>::zeros([3], &device);
            let target = Tensor::<3>::ones([h as usize, w as usize, 3], &device) * 0.5;
            let op_fwd = time(reps, || {
                let out = render(&g, &cam, bg.clone(), opts).expect("render");
                std::hint::black_box(out.features.into_data());
            });
            let op_fb = time(reps, || {
                let out = render(&g, &cam, bg.clone(), opts).expect("render");
                let loss = (out.features - target.clone()).abs().mean();
                std::hint::black_box(loss.backward());
            });
            println!(
                "{:>7} {:>8} {:>8} {:>8.2} | {:>15} {:>15} | {:>15} {:>15}",
                n,
                format!("{w}x{h}"),
                isects,
                isects as f64 / (w * h) as f64,
                fmt(cpu_fwd),
                fmt(cpu_fb),
                fmt(op_fwd),
                fmt(op_fb)
            );
        }
    }
    stages(reps);
}

/// Per-stage times of the CPU path for 20k Gaussians at 256×192.
fn stages(reps: usize) {
    let (n, w, h) = (20_000, 256, 192);
    let d = scene(n);
    let s = Scene {
        means: &d.means,
        shape: Shape::QuatScale {
            quats: &d.quats,
            scales: &d.scales,
        },
        opacities: &d.opacities,
        features: &d.features,
        channels: 3,
        background: &d.background,
    };
    let p = CameraParams::<f32>::from_camera(&camera(w, h));
    let grid = TileGrid::new(w, h);
    let values = |g: usize, out: &mut [f32]| out.copy_from_slice(&d.features[3 * g..3 * g + 3]);
    let projected = project::project_forward(&s, &p, RasterMode::Classic);
    let b = bins::bin_tiles(&projected, grid);
    let packed = raster::pack(&projected, &b, 3, values);
    let out = raster::rasterize_forward(&packed, &b, grid, w, h, &d.background, CpuSimd::Auto);
    let v = vec![0.1f32; out.rendered.len()];
    println!("stages, {n} Gaussians at {w}x{h} (wall / CPU ms):");
    let fwd = |simd| {
        time(reps, || {
            drop(raster::rasterize_forward(
                &packed,
                &b,
                grid,
                w,
                h,
                &d.background,
                simd,
            ))
        })
    };
    let bwd = |simd| {
        time(reps, || {
            drop(raster::rasterize_backward(
                &packed,
                &b,
                grid,
                w,
                h,
                &d.background,
                &out.final_t,
                &out.pixel_ends,
                &v,
                simd,
            ))
        })
    };
    let rows = [
        (
            "project",
            time(reps, || {
                drop(project::project_forward(&s, &p, RasterMode::Classic))
            }),
        ),
        (
            "tile bins + sort",
            time(reps, || drop(bins::bin_tiles(&projected, grid))),
        ),
        (
            "pack records",
            time(reps, || drop(raster::pack(&projected, &b, 3, values))),
        ),
        ("rasterize fwd", fwd(CpuSimd::Auto)),
        ("rasterize fwd, scalar", fwd(CpuSimd::Off)),
        ("rasterize bwd", bwd(CpuSimd::Auto)),
        ("rasterize bwd, scalar", bwd(CpuSimd::Off)),
    ];
    for (name, t) in rows {
        println!("  {name:>22}: {}", fmt(t));
    }
}
