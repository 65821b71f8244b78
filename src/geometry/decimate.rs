//! Quadric-error-metric edge-collapse decimation (Garland & Heckbert, "Surface Simplification
//! Using Quadric Error Metrics", SIGGRAPH 1997).
//!
//! Every vertex carries the quadric `Q = Σ_f A_f · [n; d][n; d]ᵀ` of the planes `n·x + d = 0` of
//! its incident faces (area-weighted). An edge `(a, b)` collapses to the point `x̄` minimising
//! `x̄ᵀ (Q_a + Q_b) x̄` (homogeneous `x̄ = [x; 1]`), or to the best of `a`, `b` and the midpoint when
//! that 3×3 system is singular; edges are taken cheapest first. A collapse is refused when it would
//! break the mesh:
//! - **manifoldness**: the link condition `link(a) ∩ link(b) = link(ab)` (exactly the two vertices
//!   opposite the edge), which keeps a closed 2-manifold a closed 2-manifold of the same genus;
//! - **flips**: every surviving face around `a` and `b` must keep its orientation
//!   (`n_new · n_old > 0`), a non-degenerate area and a shape quality
//!   `4√3·A / Σ lᵢ² ≥ 0.05` (no slivers, which would otherwise turn edge-on over many collapses);
//! - **boundaries**: boundary vertices never move and never disappear (an edge with two boundary
//!   endpoints is never collapsed; an interior vertex may collapse onto a boundary one), so open
//!   rims (a skirt's waist and hem) keep their exact shape.
//!
//! Attributes (skin weights, UVs, blend shapes) are not carried here; callers transfer them from
//! the original surface by closest point (see `body::makehuman`).

use crate::geometry::Mesh;
use crate::{Error, Result};
use glam::{DMat3, DVec3, Vec3};
use std::cmp::Ordering;
use std::collections::{BinaryHeap, HashMap};

/// Smallest allowed cosine between a face's normal before and after a collapse.
const MIN_NORMAL_COS: f64 = 1e-2;
/// Relative area below which a face produced by a collapse counts as degenerate.
const MIN_AREA_FRACTION: f64 = 1e-8;
/// Smallest shape quality `4√3·A / (l₀² + l₁² + l₂²)` (1 for equilateral, 0 for a sliver) a
/// collapse may create, unless the face was already worse.
const MIN_QUALITY: f64 = 0.05;

/// Shape quality of a triangle: `4√3·A / Σ lᵢ²`.
fn quality(t: &[DVec3; 3]) -> f64 {
    let twice_area = (t[1] - t[0]).cross(t[2] - t[0]).length();
    let l2 = (t[1] - t[0]).length_squared()
        + (t[2] - t[1]).length_squared()
        + (t[0] - t[2]).length_squared();
    if l2 > 0.0 {
        2.0 * 3f64.sqrt() * twice_area / l2
    } else {
        0.0
    }
}

/// A symmetric 4×4 quadric, upper triangle row-major:
/// `[a00 a01 a02 b0; a11 a12 b1; a22 b2; c]`.
#[derive(Debug, Clone, Copy, Default)]
struct Quadric([f64; 10]);

impl Quadric {
    /// `w · [n; d][n; d]ᵀ` for the plane `n·x + d = 0`.
    fn plane(n: DVec3, d: f64, w: f64) -> Self {
        Quadric([
            w * n.x * n.x,
            w * n.x * n.y,
            w * n.x * n.z,
            w * n.x * d,
            w * n.y * n.y,
            w * n.y * n.z,
            w * n.y * d,
            w * n.z * n.z,
            w * n.z * d,
            w * d * d,
        ])
    }

    fn add(&self, o: &Quadric) -> Quadric {
        let mut q = [0.0; 10];
        for (k, v) in q.iter_mut().enumerate() {
            *v = self.0[k] + o.0[k];
        }
        Quadric(q)
    }

    /// `x̄ᵀ Q x̄` with `x̄ = [x; 1]`.
    fn error(&self, x: DVec3) -> f64 {
        let q = &self.0;
        q[0] * x.x * x.x
            + 2.0 * q[1] * x.x * x.y
            + 2.0 * q[2] * x.x * x.z
            + 2.0 * q[3] * x.x
            + q[4] * x.y * x.y
            + 2.0 * q[5] * x.y * x.z
            + 2.0 * q[6] * x.y
            + q[7] * x.z * x.z
            + 2.0 * q[8] * x.z
            + q[9]
    }

    /// The minimiser of [`Quadric::error`], when the 3×3 block is well conditioned.
    fn minimiser(&self) -> Option<DVec3> {
        let q = &self.0;
        let a = DMat3::from_cols(
            DVec3::new(q[0], q[1], q[2]),
            DVec3::new(q[1], q[4], q[5]),
            DVec3::new(q[2], q[5], q[7]),
        );
        let det = a.determinant();
        let scale = (q[0] + q[4] + q[7]).powi(3);
        if det.is_nan() || det.abs() <= 1e-10 * scale.max(f64::MIN_POSITIVE) {
            return None;
        }
        let x = a.inverse() * DVec3::new(-q[3], -q[6], -q[8]);
        x.is_finite().then_some(x)
    }
}

/// A candidate collapse in the priority queue (cheapest first).
#[derive(Debug, Clone, Copy)]
struct Candidate {
    cost: f64,
    keep: u32,
    gone: u32,
    stamp_keep: u32,
    stamp_gone: u32,
    target: DVec3,
}

impl PartialEq for Candidate {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == Ordering::Equal
    }
}
impl Eq for Candidate {}
impl PartialOrd for Candidate {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Candidate {
    /// Reversed so that `BinaryHeap` pops the cheapest; ties broken by indices (determinism).
    fn cmp(&self, other: &Self) -> Ordering {
        other
            .cost
            .total_cmp(&self.cost)
            .then_with(|| other.keep.cmp(&self.keep))
            .then_with(|| other.gone.cmp(&self.gone))
    }
}

/// What a decimation did.
#[derive(Debug, Clone)]
pub struct Decimation {
    /// The simplified mesh (unreferenced vertices dropped, indices compacted).
    pub mesh: Mesh,
    /// For each output vertex, the input vertex it descends from (the survivor of its collapses).
    pub source_vertex: Vec<u32>,
    /// Number of boundary vertices that were locked in place.
    pub locked_boundary_vertices: usize,
    /// True when the target count was reached; false when every remaining collapse would have
    /// broken manifoldness, flipped a face or moved a boundary.
    pub reached_target: bool,
}

/// Simplifies `mesh` to at most `target_vertices` vertices by quadric edge collapse (module docs).
///
/// The input must be edge-manifold (every edge in one or two faces) without degenerate faces;
/// unreferenced vertices are ignored. `progress` is called with the number of collapses done.
pub fn decimate(
    mesh: &Mesh,
    target_vertices: usize,
    mut progress: impl FnMut(usize),
) -> Result<Decimation> {
    if target_vertices < 4 {
        return Err(Error::invalid(
            "decimation target",
            format!("at least 4 vertices, got {target_vertices}"),
        ));
    }
    let nv = mesh.vertex_count();
    let mut pos: Vec<DVec3> = mesh.positions.iter().map(|p| p.as_dvec3()).collect();
    let mut faces: Vec<[u32; 3]> = mesh.faces.clone();
    let mut face_alive = vec![true; faces.len()];

    // Edge valence: manifold check and boundary detection.
    let mut edge_faces: HashMap<(u32, u32), u32> = HashMap::with_capacity(faces.len() * 2);
    for (fi, f) in faces.iter().enumerate() {
        if f[0] == f[1] || f[1] == f[2] || f[0] == f[2] {
            return Err(Error::invalid(
                "mesh to decimate",
                format!("face {fi} = {f:?} repeats a vertex"),
            ));
        }
        for k in 0..3 {
            let (a, b) = (f[k], f[(k + 1) % 3]);
            *edge_faces.entry((a.min(b), a.max(b))).or_insert(0) += 1;
        }
    }
    if let Some(((a, b), n)) = edge_faces.iter().find(|(_, n)| **n > 2) {
        return Err(Error::invalid(
            "mesh to decimate",
            format!("edge-manifold input; edge ({a}, {b}) is shared by {n} faces"),
        ));
    }
    let mut boundary = vec![false; nv];
    for (&(a, b), &n) in &edge_faces {
        if n == 1 {
            boundary[a as usize] = true;
            boundary[b as usize] = true;
        }
    }
    drop(edge_faces);

    let mut vfaces: Vec<Vec<u32>> = vec![Vec::new(); nv];
    let mut quadric = vec![Quadric::default(); nv];
    for (fi, f) in faces.iter().enumerate() {
        let [a, b, c] = f.map(|i| pos[i as usize]);
        let cross = (b - a).cross(c - a);
        let area2 = cross.length();
        if area2 > 0.0 {
            let n = cross / area2;
            let q = Quadric::plane(n, -n.dot(a), 0.5 * area2);
            for &v in f {
                quadric[v as usize] = quadric[v as usize].add(&q);
            }
        }
        for &v in f {
            vfaces[v as usize].push(fi as u32);
        }
    }
    let referenced: Vec<bool> = vfaces.iter().map(|f| !f.is_empty()).collect();
    let mut alive_count = referenced.iter().filter(|&&r| r).count();
    let mut alive = referenced.clone();
    let mut stamp = vec![0u32; nv];
    let mean_area = {
        let total: f64 = faces
            .iter()
            .map(|f| {
                let [a, b, c] = f.map(|i| pos[i as usize]);
                0.5 * (b - a).cross(c - a).length()
            })
            .sum();
        total / faces.len().max(1) as f64
    };
    let min_area = MIN_AREA_FRACTION * mean_area;

    let neighbours = |v: u32, faces: &[[u32; 3]], vfaces: &[Vec<u32>]| -> Vec<u32> {
        let mut n: Vec<u32> = vfaces[v as usize]
            .iter()
            .flat_map(|&f| faces[f as usize])
            .filter(|&u| u != v)
            .collect();
        n.sort_unstable();
        n.dedup();
        n
    };

    let candidate = |a: u32, b: u32, pos: &[DVec3], quadric: &[Quadric], stamp: &[u32]| {
        // Keep the boundary vertex (it does not move); two boundary vertices never collapse.
        let (keep, gone) = match (boundary[a as usize], boundary[b as usize]) {
            (true, true) => return None,
            (false, true) => (b, a),
            _ => (a, b),
        };
        let q = quadric[keep as usize].add(&quadric[gone as usize]);
        let target = if boundary[keep as usize] {
            pos[keep as usize]
        } else {
            let pk = pos[keep as usize];
            let pg = pos[gone as usize];
            let mut best = [pk, pg, 0.5 * (pk + pg)]
                .into_iter()
                .min_by(|x, y| q.error(*x).total_cmp(&q.error(*y)))
                .expect("three points");
            if let Some(x) = q.minimiser() {
                // Guard against far-away minimisers of nearly flat neighbourhoods.
                let reach = (pk - pg).length() * 2.0;
                if (x - 0.5 * (pk + pg)).length() <= reach && q.error(x) <= q.error(best) {
                    best = x;
                }
            }
            best
        };
        Some(Candidate {
            cost: q.error(target).max(0.0),
            keep,
            gone,
            stamp_keep: stamp[keep as usize],
            stamp_gone: stamp[gone as usize],
            target,
        })
    };

    let mut heap = BinaryHeap::new();
    let mut collapses = 0usize;
    // Refused candidates leave the queue; a rebuild gives them another chance once their
    // neighbourhood has changed, until a whole pass makes no progress.
    let mut collapses_at_rebuild = usize::MAX;
    while alive_count > target_vertices && collapses != collapses_at_rebuild {
        collapses_at_rebuild = collapses;
        heap.clear();
        for v in 0..nv as u32 {
            if !alive[v as usize] {
                continue;
            }
            for u in neighbours(v, &faces, &vfaces) {
                if u > v
                    && let Some(c) = candidate(v, u, &pos, &quadric, &stamp)
                {
                    heap.push(c);
                }
            }
        }
        while alive_count > target_vertices {
            let Some(c) = heap.pop() else { break };
            let (k, g) = (c.keep as usize, c.gone as usize);
            if !alive[k] || !alive[g] || stamp[k] != c.stamp_keep || stamp[g] != c.stamp_gone {
                continue;
            }
            if !collapse_is_valid(&c, &pos, &faces, &vfaces, min_area, &neighbours) {
                continue;
            }
            // Collapse g into k at c.target.
            for &fi in &vfaces[g].clone() {
                let f = &mut faces[fi as usize];
                if f.contains(&c.keep) {
                    face_alive[fi as usize] = false;
                    for &v in f.iter() {
                        if v != c.gone {
                            vfaces[v as usize].retain(|&x| x != fi);
                        }
                    }
                } else {
                    for v in f.iter_mut() {
                        if *v == c.gone {
                            *v = c.keep;
                        }
                    }
                    vfaces[k].push(fi);
                }
            }
            vfaces[g].clear();
            alive[g] = false;
            alive_count -= 1;
            pos[k] = c.target;
            quadric[k] = quadric[k].add(&quadric[g]);
            stamp[k] += 1;
            stamp[g] += 1;
            for u in neighbours(c.keep, &faces, &vfaces) {
                if let Some(cand) = candidate(c.keep, u, &pos, &quadric, &stamp) {
                    heap.push(cand);
                }
            }
            collapses += 1;
            if collapses.is_multiple_of(256) {
                progress(collapses);
            }
        }
    }
    progress(collapses);

    // Compact.
    let mut remap = vec![u32::MAX; nv];
    let mut positions = Vec::with_capacity(alive_count);
    let mut source_vertex = Vec::with_capacity(alive_count);
    for v in 0..nv {
        if alive[v] && !vfaces[v].is_empty() {
            remap[v] = positions.len() as u32;
            positions.push(pos[v].as_vec3());
            source_vertex.push(v as u32);
        }
    }
    let out_faces: Vec<[u32; 3]> = faces
        .iter()
        .zip(&face_alive)
        .filter(|(_, a)| **a)
        .map(|(f, _)| f.map(|v| remap[v as usize]))
        .collect();
    let reached_target = positions.len() <= target_vertices;
    Ok(Decimation {
        mesh: Mesh::new(positions, out_faces)?,
        source_vertex,
        locked_boundary_vertices: boundary
            .iter()
            .zip(&referenced)
            .filter(|(b, r)| **b && **r)
            .count(),
        reached_target,
    })
}

/// The link condition and the no-flip / no-degeneracy test for collapsing `c.gone` into `c.keep`.
fn collapse_is_valid(
    c: &Candidate,
    pos: &[DVec3],
    faces: &[[u32; 3]],
    vfaces: &[Vec<u32>],
    min_area: f64,
    neighbours: &impl Fn(u32, &[[u32; 3]], &[Vec<u32>]) -> Vec<u32>,
) -> bool {
    let (k, g) = (c.keep, c.gone);
    let shared: Vec<u32> = vfaces[g as usize]
        .iter()
        .copied()
        .filter(|&f| faces[f as usize].contains(&k))
        .collect();
    if shared.len() != 2 {
        return false;
    }
    let nk = neighbours(k, faces, vfaces);
    let ng = neighbours(g, faces, vfaces);
    let common = nk.iter().filter(|v| ng.binary_search(v).is_ok()).count();
    if common != 2 {
        return false;
    }
    // A tetrahedron-like closed piece would collapse to a doubled triangle.
    if nk.len() <= 3 && ng.len() <= 3 {
        return false;
    }
    for v in [k, g] {
        for &fi in &vfaces[v as usize] {
            let f = faces[fi as usize];
            if f.contains(&k) && f.contains(&g) {
                continue;
            }
            let old = f.map(|i| pos[i as usize]);
            let new = f.map(|i| {
                if i == k || i == g {
                    c.target
                } else {
                    pos[i as usize]
                }
            });
            let n_old = (old[1] - old[0]).cross(old[2] - old[0]);
            let n_new = (new[1] - new[0]).cross(new[2] - new[0]);
            let len_new = n_new.length();
            if 0.5 * len_new <= min_area {
                return false;
            }
            if n_old.dot(n_new) <= MIN_NORMAL_COS * n_old.length() * len_new {
                return false;
            }
            let q_new = quality(&new);
            if q_new < MIN_QUALITY && q_new < quality(&old) {
                return false;
            }
        }
    }
    true
}

/// Signed volume enclosed by a closed, consistently oriented mesh (divergence theorem).
pub fn enclosed_volume(mesh: &Mesh) -> f64 {
    (0..mesh.face_count())
        .map(|f| {
            let [a, b, c] = mesh.triangle(f).map(Vec3::as_dvec3);
            a.dot(b.cross(c)) / 6.0
        })
        .sum()
}

/// Total surface area.
pub fn surface_area(mesh: &Mesh) -> f64 {
    (0..mesh.face_count())
        .map(|f| {
            let [a, b, c] = mesh.triangle(f).map(Vec3::as_dvec3);
            0.5 * (b - a).cross(c - a).length()
        })
        .sum()
}
