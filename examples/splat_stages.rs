//! Times the CPU rasterizer's stages on one benchmark scene (a profiling aid):
//! `cargo run --example splat_stages -- 20000 256 192`. Besides wall time it prints the process
//! CPU time per stage (from `/proc/self/stat`, Linux), which stays meaningful on a loaded machine.
use glam::Vec3;
use pica::capture::Camera;
use pica::splat::cpu::{self, CameraParams, RasterMode, Scene, TileGrid, bins, project, raster};
use std::time::Instant;

/// Process CPU time (user + system, all threads) in seconds, or NaN off Linux.
fn cpu_seconds() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let fields: Vec<&str> = stat
        .rsplit_once(')')
        .map(|(_, rest)| rest.split_whitespace().collect())
        .unwrap_or_default();
    let tick = |i: usize| fields.get(i).and_then(|v| v.parse::<f64>().ok());
    match (tick(11), tick(12)) {
        (Some(u), Some(s)) => (u + s) / 100.0,
        _ => f64::NAN,
    }
}

/// Mean wall and CPU milliseconds of `reps` runs of `f` (after one warm-up run).
fn measure(reps: usize, mut f: impl FnMut()) -> (f64, f64) {
    f();
    let (t, c) = (Instant::now(), cpu_seconds());
    for _ in 0..reps {
        f();
    }
    (
        t.elapsed().as_secs_f64() * 1e3 / reps as f64,
        (cpu_seconds() - c) * 1e3 / reps as f64,
    )
}

fn main() {
    let args: Vec<usize> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    let (n, w, h) = match args[..] {
        [n, w, h] => (n, w as u32, h as u32),
        _ => (20_000, 256, 192),
    };
    // Same scene as benches/splat.rs.
    let mut state = 0x1234_5678_9abc_def1u64;
    let mut next = move || {
        state ^= state >> 12;
        state ^= state << 25;
        state ^= state >> 27;
        ((state.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 40) as f32) / (1u64 << 24) as f32
    };
    let (mut means, mut quats, mut scales, mut opacities, mut features) =
        (vec![], vec![], vec![], vec![], vec![]);
    for _ in 0..n {
        means.extend([
            (next() - 0.5) * 1.6,
            (next() - 0.5) * 2.0,
            (next() - 0.5) * 1.0,
        ]);
        quats.extend([next() - 0.5, next() - 0.5, next() - 0.5, next() - 0.5]);
        for _ in 0..3 {
            scales.push((0.004f32.ln() + next() * 10f32.ln()).exp());
        }
        opacities.push(0.1 + 0.9 * next());
        features.extend([next(), next(), next()]);
    }
    let bg = [0.0f32; 3];
    let scene = Scene {
        means: &means,
        quats: &quats,
        scales: &scales,
        opacities: &opacities,
        features: &features,
        channels: 3,
        background: &bg,
    };
    let cam = Camera::look_at(
        Vec3::new(0.0, 0.0, -3.0),
        Vec3::ZERO,
        Vec3::new(0.0, -1.0, 0.0),
        0.75,
        w,
        h,
    )
    .expect("valid camera");
    let p = CameraParams::<f32>::from_camera(&cam);
    let grid = TileGrid::new(w, h);
    let values = |g: usize, out: &mut [f32]| out.copy_from_slice(&features[3 * g..3 * g + 3]);
    let projected = project::project_forward(&scene, &p, RasterMode::Classic);
    let b = bins::bin_tiles(&projected, grid);
    let packed = raster::pack(&projected, &b, 3, values);
    let out = raster::rasterize_forward(&packed, &b, grid, w, h, &bg);
    let v = vec![0.1f32; out.rendered.len()];
    let opts = Default::default();
    let reps = 10;
    let rows = [
        (
            "project",
            measure(reps, || {
                drop(project::project_forward(&scene, &p, RasterMode::Classic))
            }),
        ),
        (
            "bin",
            measure(reps, || drop(bins::bin_tiles(&projected, grid))),
        ),
        (
            "pack",
            measure(reps, || drop(raster::pack(&projected, &b, 3, values))),
        ),
        (
            "raster fwd",
            measure(reps, || {
                drop(raster::rasterize_forward(&packed, &b, grid, w, h, &bg))
            }),
        ),
        (
            "raster bwd",
            measure(reps, || {
                drop(raster::rasterize_backward(
                    &packed,
                    &b,
                    grid,
                    w,
                    h,
                    &bg,
                    &out.final_t,
                    &out.pixel_ends,
                    &v,
                ))
            }),
        ),
        (
            "forward",
            measure(reps, || drop(cpu::forward(&scene, &p, opts))),
        ),
        (
            "fwd+bwd",
            measure(reps, || {
                let f = cpu::forward(&scene, &p, opts);
                drop(cpu::backward(&scene, &p, opts, f.view(), &v));
            }),
        ),
    ];
    for (name, (wall, cpu)) in rows {
        println!("{name:>12}: wall {wall:8.2} ms   cpu {cpu:8.2} ms");
    }
    println!(
        "{n} Gaussians at {w}x{h}: {} intersections, {:.2} per pixel, {} rayon threads",
        b.num_intersections(),
        b.num_intersections() as f64 / (w * h) as f64,
        rayon::current_num_threads()
    );
}
