//! Geometry benchmarks: closest point on a ~10k-face mesh (BVH build, refit, serial and rayon
//! batch queries against brute force), kd-tree nearest vertex against brute force, and
//! BFS-parity coarsening. Every figure is also given as a ratio to a baseline run in the same
//! process.
//!
//! Run: `cargo bench --profile dev --bench geometry` (the dev profile optimises our crate; a
//! release build of the whole stack takes far longer to compile).

use glam::Vec3;
use pica::geometry::{
    Mesh, PointTree, TriangleBvh, closest_point_brute_force, coarsen, default_centres,
    vertex_vertex_adjacency,
};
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

/// Deterministic pseudo-random queries in a shell around the unit sphere (like cloth vertices
/// near a body).
fn shell_queries(n: usize) -> Vec<Vec3> {
    let mut s = 0x9e37_79b9_7f4a_7c15u64;
    let mut next = || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 40) as f32 / (1u64 << 24) as f32
    };
    (0..n)
        .map(|_| {
            let d = Vec3::new(next() - 0.5, next() - 0.5, next() - 0.5).normalize_or(Vec3::X);
            d * (0.9 + 0.25 * next())
        })
        .collect()
}

fn main() {
    let threads = rayon::current_num_threads();
    let mesh = bumpy_sphere(70, 72);
    let queries = shell_queries(5000);
    println!(
        "mesh: {} vertices, {} faces; {} queries; {threads} rayon threads",
        mesh.vertex_count(),
        mesh.face_count(),
        queries.len()
    );

    // Closest point.
    let build = best_ms(5, || TriangleBvh::new(&mesh).expect("faces"));
    let mut bvh = TriangleBvh::new(&mesh).expect("faces");
    let moved: Vec<Vec3> = mesh.positions.iter().map(|p| *p * 1.01).collect();
    let refit = best_ms(5, || bvh.refit(&moved).expect("same size"));
    bvh.refit(&mesh.positions).expect("same size");
    let serial = best_ms(5, || {
        queries
            .iter()
            .map(|&q| bvh.closest_point(q).expect("finite").distance)
            .sum::<f32>()
    });
    let batch = best_ms(5, || bvh.closest_points(&queries).expect("finite"));
    let within = best_ms(5, || {
        bvh.closest_points_within(&queries, 0.02).expect("finite")
    });
    let brute_n = 100;
    let brute = best_ms(1, || {
        queries[..brute_n]
            .iter()
            .map(|&q| closest_point_brute_force(&mesh, q).expect("faces").distance)
            .sum::<f32>()
    }) * queries.len() as f64
        / brute_n as f64;
    println!("closest point: BVH build {build:.2} ms, refit {refit:.2} ms");
    println!(
        "closest point within 2 cm (collision-style), {} queries: rayon batch {within:.2} ms",
        queries.len()
    );
    println!(
        "closest point, {} queries: brute force {brute:.1} ms (extrapolated from {brute_n}), \
         BVH serial {serial:.2} ms ({:.0}x), BVH rayon batch {batch:.2} ms ({:.0}x brute, {:.1}x serial)",
        queries.len(),
        brute / serial,
        brute / batch,
        serial / batch
    );

    // kd-tree nearest vertex.
    let kd_build = best_ms(5, || PointTree::new(&mesh.positions).expect("points"));
    let tree = PointTree::new(&mesh.positions).expect("points");
    let kd_batch = best_ms(5, || tree.nearest_batch(&queries).expect("finite"));
    let kd_brute = best_ms(1, || {
        queries[..brute_n]
            .iter()
            .map(|&q| {
                mesh.positions
                    .iter()
                    .map(|p| p.distance_squared(q))
                    .fold(f32::INFINITY, f32::min)
            })
            .sum::<f32>()
    }) * queries.len() as f64
        / brute_n as f64;
    println!(
        "nearest vertex, {} queries: kd build {kd_build:.2} ms, kd batch {kd_batch:.2} ms, \
         brute force {kd_brute:.1} ms ({:.0}x)",
        queries.len(),
        kd_brute / kd_batch
    );

    // Coarsening.
    let adj = vertex_vertex_adjacency(&mesh);
    let centres_ms = best_ms(1, || default_centres(&adj));
    let centres = default_centres(&adj);
    let coarse_ms = best_ms(3, || coarsen(&adj, &centres, 3).expect("centres"));
    let h = coarsen(&adj, &centres, 3).expect("centres");
    println!(
        "coarsening ({} vertices): exact graph centre {centres_ms:.1} ms, 3 levels {coarse_ms:.2} ms, \
         edges per level {:?}",
        mesh.vertex_count(),
        h.levels.iter().map(|l| l.edges.len()).collect::<Vec<_>>()
    );
}
