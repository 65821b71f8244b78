//! Procedural meshes used as test inputs, benchmark scenes and simple bodies: the subdivided
//! icosahedron and the latitude–longitude sphere with a radius function.

use super::Mesh;
use glam::Vec3;
use std::collections::HashMap;

/// The icosahedron's 12 vertices (normalised) and 20 outward-wound faces.
fn icosahedron() -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let t = (1.0 + 5f32.sqrt()) / 2.0;
    let positions = [
        (-1.0, t, 0.0),
        (1.0, t, 0.0),
        (-1.0, -t, 0.0),
        (1.0, -t, 0.0),
        (0.0, -1.0, t),
        (0.0, 1.0, t),
        (0.0, -1.0, -t),
        (0.0, 1.0, -t),
        (t, 0.0, -1.0),
        (t, 0.0, 1.0),
        (-t, 0.0, -1.0),
        (-t, 0.0, 1.0),
    ]
    .iter()
    .map(|&(x, y, z)| Vec3::new(x, y, z).normalize())
    .collect();
    let faces = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    (positions, faces)
}

/// An icosphere of `radius`: the icosahedron with `subdivisions` rounds of 4-to-1 midpoint
/// subdivision, every vertex projected to the sphere; outward-wound, closed, genus 0, with
/// `10·4ˢ + 2` vertices. Vertex order: the 12 base vertices, then midpoints in creation order.
pub fn icosphere(subdivisions: usize, radius: f32) -> Mesh {
    let (mut pos, mut faces) = icosahedron();
    for _ in 0..subdivisions {
        let mut mid: HashMap<(u32, u32), u32> = HashMap::new();
        let mut next = Vec::with_capacity(faces.len() * 4);
        for [a, b, c] in faces {
            let mut midpoint = |x: u32, y: u32| {
                *mid.entry((x.min(y), x.max(y))).or_insert_with(|| {
                    pos.push(((pos[x as usize] + pos[y as usize]) * 0.5).normalize());
                    (pos.len() - 1) as u32
                })
            };
            let (ab, bc, ca) = (midpoint(a, b), midpoint(b, c), midpoint(c, a));
            next.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        faces = next;
    }
    Mesh::new(pos.into_iter().map(|p| p * radius).collect(), faces)
        .expect("icosphere indices are in range")
}

/// A closed latitude–longitude sphere: poles on ±y, `n_lat − 1` rings of `n_lon` vertices
/// (≈ 2·n_lat·n_lon faces, outward-wound), the vertex at polar angle θ and azimuth φ placed at
/// distance `radius(θ, φ)` from the origin. Needs `n_lat ≥ 2`, `n_lon ≥ 3`.
pub fn uv_sphere(n_lat: usize, n_lon: usize, radius: impl Fn(f32, f32) -> f32) -> Mesh {
    let (n_lat, n_lon) = (n_lat.max(2), n_lon.max(3));
    let mut pos = vec![Vec3::Y * radius(0.0, 0.0)];
    for i in 1..n_lat {
        let th = std::f32::consts::PI * i as f32 / n_lat as f32;
        for j in 0..n_lon {
            let ph = 2.0 * std::f32::consts::PI * j as f32 / n_lon as f32;
            pos.push(
                radius(th, ph) * Vec3::new(th.sin() * ph.cos(), th.cos(), th.sin() * ph.sin()),
            );
        }
    }
    pos.push(-Vec3::Y * radius(std::f32::consts::PI, 0.0));
    let s = (pos.len() - 1) as u32;
    let ring = |i: usize, j: usize| (1 + (i - 1) * n_lon + j % n_lon) as u32;
    let mut faces = Vec::new();
    for j in 0..n_lon {
        faces.push([0, ring(1, j + 1), ring(1, j)]);
        faces.push([s, ring(n_lat - 1, j), ring(n_lat - 1, j + 1)]);
    }
    for i in 1..n_lat - 1 {
        for j in 0..n_lon {
            faces.push([ring(i, j), ring(i, j + 1), ring(i + 1, j + 1)]);
            faces.push([ring(i, j), ring(i + 1, j + 1), ring(i + 1, j)]);
        }
    }
    Mesh::new(pos, faces).expect("uv sphere indices are in range")
}
