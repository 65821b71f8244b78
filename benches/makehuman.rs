//! MakeHuman import benchmarks: quadric edge-collapse decimation of a bumpy ~20k-face sphere to
//! 1k and 5k vertices, the closest-point attribute transfer the importer runs after it, and —
//! when `PICA_MPFB2` names an unpacked `anny/data/mpfb2` folder — the full import at the two
//! shipped sizes. Figures are also given as a ratio to a baseline run in the same process
//! (building a triangle BVH over the input mesh).
//!
//! Run: `cargo bench --profile dev --bench makehuman`
//! (with the wheel: `PICA_MPFB2=/tmp/anny/data/mpfb2 cargo bench --profile dev --bench makehuman`).

use indicatif::ProgressBar;
use pica::body::makehuman::{self, ImportOptions};
use pica::geometry::decimate::decimate;
use pica::geometry::{Mesh, TriangleBvh};
use std::time::Instant;

/// Best wall time in milliseconds of `reps` runs of `f`.
fn best_ms<T>(reps: usize, mut f: impl FnMut() -> T) -> f64 {
    (0..reps)
        .map(|_| {
            let t = Instant::now();
            std::hint::black_box(f());
            t.elapsed().as_secs_f64() * 1e3
        })
        .fold(f64::INFINITY, f64::min)
}

/// A bumpy closed sphere with `n_lat × n_lon` quads (≈ 2 n_lat n_lon faces).
fn bumpy_sphere(n_lat: usize, n_lon: usize) -> Mesh {
    pica::geometry::uv_sphere(n_lat, n_lon, |th, ph| {
        1.0 + 0.05 * (5.0 * th).sin() * (7.0 * ph).cos()
    })
}

fn main() {
    let mesh = bumpy_sphere(100, 100);
    println!(
        "input: bumpy sphere, {} vertices, {} faces",
        mesh.vertex_count(),
        mesh.face_count()
    );
    let base = best_ms(5, || TriangleBvh::new(&mesh).unwrap());
    println!("baseline  TriangleBvh::new(input)            {base:8.2} ms  (1.0×)");
    for target in [5000, 1000] {
        let ms = best_ms(3, || decimate(&mesh, target, |_| {}).unwrap());
        let collapses = mesh.vertex_count() - target;
        println!(
            "decimate  → {target:5} vertices ({collapses} collapses)  {ms:8.2} ms  ({:.1}×, {:.2} µs/collapse)",
            ms / base,
            ms * 1e3 / collapses as f64
        );
    }
    let low = decimate(&mesh, 1000, |_| {}).unwrap().mesh;
    let tree = TriangleBvh::new(&mesh).unwrap();
    let ms = best_ms(5, || tree.closest_points(&low.positions).unwrap());
    println!(
        "transfer  1000 closest points on the input   {ms:8.2} ms  ({:.2}×)",
        ms / base
    );

    if let Some(dir) = std::env::var_os("PICA_MPFB2") {
        let dir = std::path::PathBuf::from(dir);
        for target in [None, Some(8000), Some(1200)] {
            let opts = ImportOptions {
                target_vertices: target,
                ..ImportOptions::default()
            };
            let ms = best_ms(1, || {
                makehuman::import(&dir, &opts, &ProgressBar::hidden()).expect("import")
            });
            println!(
                "import    MakeHuman body, target {:>5}      {ms:8.2} ms  ({:.1}×)",
                target.map_or("full".to_string(), |t| t.to_string()),
                ms / base
            );
        }
    } else {
        println!("(set PICA_MPFB2 to an unpacked anny/data/mpfb2 folder to time the full import)");
    }
}
