//! Barycentric sampling of points on faces: fixed, well-spread layouts of `k = 1..=16` points per
//! face (the same barycentrics on every face), or seeded uniform random points.
//!
//! A point with barycentrics `b` on face `(p1, p2, p3)` is `x = Σ_j b_j p_j` (PICA eq. 1 without the
//! normal offset).

use super::Mesh;
use crate::{Error, Result};
use glam::{Vec2, Vec3};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use std::sync::OnceLock;

/// Largest fixed layout.
pub const MAX_LAYOUT_POINTS: usize = 16;

/// Points per face used by default for Gaussians.
pub const DEFAULT_POINTS_PER_FACE: usize = 13;

/// How points are placed on each face.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BaryLayout {
    /// The fixed spread layout of `k` points ([`spread_layout`]), identical on every face.
    Spread(usize),
    /// `k` independent uniform points per face from a generator seeded with `seed`.
    Random { per_face: usize, seed: u64 },
}

impl Default for BaryLayout {
    fn default() -> Self {
        BaryLayout::Spread(DEFAULT_POINTS_PER_FACE)
    }
}

/// Sample locations: parallel arrays of face index and barycentrics, face-major.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FaceSamples {
    pub face: Vec<u32>,
    pub bary: Vec<[f32; 3]>,
}

impl FaceSamples {
    pub fn len(&self) -> usize {
        self.face.len()
    }

    pub fn is_empty(&self) -> bool {
        self.face.is_empty()
    }

    /// World positions `x = Σ_j b_j p_j` on `mesh` (which must have the sampled faces).
    pub fn positions(&self, mesh: &Mesh) -> Result<Vec<Vec3>> {
        if let Some(&f) = self.face.iter().find(|&&f| f as usize >= mesh.face_count()) {
            return Err(Error::invalid(
                "face samples",
                format!("face {f} past the mesh's {} faces", mesh.face_count()),
            ));
        }
        Ok(self
            .face
            .iter()
            .zip(&self.bary)
            .map(|(&f, b)| {
                let [p, q, r] = mesh.triangle(f as usize);
                b[0] * p + b[1] * q + b[2] * r
            })
            .collect())
    }
}

/// Places points on every one of `face_count` faces.
pub fn sample_faces(face_count: usize, layout: BaryLayout) -> Result<FaceSamples> {
    match layout {
        BaryLayout::Spread(k) => {
            let pts = spread_layout(k)?;
            Ok(FaceSamples {
                face: (0..face_count as u32)
                    .flat_map(|f| std::iter::repeat_n(f, k))
                    .collect(),
                bary: (0..face_count).flat_map(|_| pts.iter().copied()).collect(),
            })
        }
        BaryLayout::Random { per_face, seed } => {
            if per_face == 0 {
                return Err(Error::invalid("points per face", "must be at least 1"));
            }
            let mut rng = StdRng::seed_from_u64(seed);
            let n = face_count * per_face;
            Ok(FaceSamples {
                face: (0..face_count as u32)
                    .flat_map(|f| std::iter::repeat_n(f, per_face))
                    .collect(),
                bary: (0..n)
                    .map(|_| uniform_barycentric(rng.random(), rng.random()))
                    .collect(),
            })
        }
    }
}

/// Uniform barycentrics from two uniforms in [0, 1) (Osada et al. 2002):
/// `b = (1 − √u, √u (1 − v), √u v)`.
pub fn uniform_barycentric(u: f32, v: f32) -> [f32; 3] {
    let s = u.sqrt();
    [1.0 - s, s * (1.0 - v), s * v]
}

/// The fixed layout of `k ∈ 1..=16` barycentric points: a centroidal Voronoi tessellation of the
/// triangle (Lloyd's algorithm, 60 iterations, over a 2 016-point lattice in the equilateral
/// reference triangle, started from a Halton sequence), so the points cover the face evenly and
/// are the same on every run and machine. `k = 1` is the centroid.
pub fn spread_layout(k: usize) -> Result<Vec<[f32; 3]>> {
    if !(1..=MAX_LAYOUT_POINTS).contains(&k) {
        return Err(Error::invalid(
            "points per face",
            format!("fixed layouts exist for 1..={MAX_LAYOUT_POINTS}, got {k}"),
        ));
    }
    static LAYOUTS: OnceLock<Vec<Vec<[f32; 3]>>> = OnceLock::new();
    let all = LAYOUTS.get_or_init(|| (1..=MAX_LAYOUT_POINTS).map(lloyd_layout).collect());
    Ok(all[k - 1].clone())
}

/// Corners of the equilateral reference triangle.
const REF: [Vec2; 3] = [
    Vec2::new(0.0, 0.0),
    Vec2::new(1.0, 0.0),
    Vec2::new(0.5, 0.866_025_4),
];

fn to_ref(b: [f32; 3]) -> Vec2 {
    b[0] * REF[0] + b[1] * REF[1] + b[2] * REF[2]
}

fn from_ref(p: Vec2) -> [f32; 3] {
    let b2 = p.y / REF[2].y;
    let b1 = p.x - 0.5 * b2;
    [1.0 - b1 - b2, b1, b2]
}

fn halton(i: u32, base: u32) -> f32 {
    let (mut f, mut r, mut i) = (1.0f64, 0.0f64, i);
    while i > 0 {
        f /= base as f64;
        r += f * (i % base) as f64;
        i /= base;
    }
    r as f32
}

fn lloyd_layout(k: usize) -> Vec<[f32; 3]> {
    // Lattice of cell centres: for n = 63 rows, points (i + ½, j + ½)/n in barycentric terms.
    const N: usize = 63;
    let mut lattice = Vec::new();
    for i in 0..N {
        for j in 0..N - i {
            let b1 = (i as f32 + 1.0 / 3.0) / N as f32;
            let b2 = (j as f32 + 1.0 / 3.0) / N as f32;
            lattice.push(to_ref([1.0 - b1 - b2, b1, b2]));
        }
    }
    let mut sites: Vec<Vec2> = (0..k as u32)
        .map(|i| to_ref(uniform_barycentric(halton(i + 1, 2), halton(i + 1, 3))))
        .collect();
    let mut sum = vec![(Vec2::ZERO, 0u32); k];
    for _ in 0..60 {
        sum.iter_mut().for_each(|s| *s = (Vec2::ZERO, 0));
        for &p in &lattice {
            let best = (0..k)
                .min_by(|&a, &b| {
                    p.distance_squared(sites[a])
                        .total_cmp(&p.distance_squared(sites[b]))
                })
                .expect("k ≥ 1");
            sum[best].0 += p;
            sum[best].1 += 1;
        }
        for (s, &(acc, c)) in sites.iter_mut().zip(&sum) {
            if c > 0 {
                *s = acc / c as f32;
            }
        }
    }
    sites.into_iter().map(from_ref).collect()
}
